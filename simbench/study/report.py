"""Study outputs: ``table.md`` (the paper's Table 3 / Table 4 format) and the two figures."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.io import atomic_write_bytes

os.environ.setdefault("MPLBACKEND", "Agg")

#: rows of the main table, in order (method key, printed name)
MAIN_ROWS = (
    ("rvt_1x@0", "RVT_1x, zero delay (Δ = 0 reference)"),
    ("rvt_1x", "RVT_1x"),
    ("rvt_1x+cv", "RVT_1x + constant velocity"),
    ("rvt_1x+kalman", "RVT_1x + Kalman"),
    ("ft-only_1x", "FT-only_1x"),
    ("chronofuse_1x", "ChronoFuse_1x"),
    ("rvt_mix", "RVT_Mix"),
    ("rvt_mix+kalman", "RVT_Mix + Kalman"),
    ("chronofuse_mix", "ChronoFuse_Mix"),
)
ABLATION_ROWS = (("ft-only_1x", "FT-only (future targets, no fusion)"),
                 ("chronofuse-nores_1x", "ChronoFuse-nores (F̃ = R)"),
                 ("chronofuse_1x", "ChronoFuse (F̃ = F + R)"))


def _fmt(v: Any) -> str:
    return "–" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.2f}"


def _avg(vals: list) -> float | None:
    vals = [v for v in vals if v is not None]
    return float(np.mean(vals)) if vals else None


def speed_label(k: float) -> str:
    return f"{k:g}×"


def latency_loss(rows: dict, speeds: list[float]) -> dict[str, float | None]:
    """sAP_rvt@0 − sAP_rvt@Δ per speed (points)."""
    out = {}
    for k in speeds:
        a, b = rows["rvt_1x@0"][str(k)]["sAP"], rows["rvt_1x"][str(k)]["sAP"]
        out[str(k)] = None if a is None or b is None else a - b
    return out


def recovery(rows: dict, speeds: list[float]) -> dict[str, dict[str, float | None]]:
    """(sAP_m − sAP_rvt@Δ) / (sAP_rvt@0 − sAP_rvt@Δ) per method and speed (undefined where the loss ≤ 0)."""
    from chronofuse.eval import recovery_fraction

    out: dict[str, dict[str, float | None]] = {}
    for key, _ in MAIN_ROWS:
        if key in ("rvt_1x@0", "rvt_1x") or key not in rows:
            continue
        out[key] = {}
        for k in speeds:
            m, d, z = rows[key][str(k)]["sAP"], rows["rvt_1x"][str(k)]["sAP"], rows["rvt_1x@0"][str(k)]["sAP"]
            try:
                out[key][str(k)] = None if None in (m, d, z) or z - d <= 0 else float(recovery_fraction(m, d, z))
            except (ValueError, ZeroDivisionError):
                out[key][str(k)] = None
    return out


def table_md(rows: dict, speeds: list[float], meta: dict[str, Any]) -> str:
    """The markdown report: main sAP table, sAP50/sAP75, latency loss and recovery, 1× ablation."""
    hdr = "| Method | " + " | ".join(speed_label(k) for k in speeds) + " | Avg |"
    sep = "|---|" + "---:|" * (len(speeds) + 1)
    lines = [f"# Motion-speed robustness (sAP, Δ = {meta['horizon_ms']} ms)", "",
             f"Preset `{meta['preset']}`; scene `{meta['scene']}` at {meta['resolution']}; model size "
             f"`{meta['size']}`; hardware: {meta['hardware']}. Regenerate: `{meta['command']}`.", "",
             "## sAP (COCO AP@.50:.95 against ground truth at t_k + Δ, percent)", "", hdr, sep]
    for key, name in MAIN_ROWS:
        if key not in rows:
            continue
        vals = [rows[key][str(k)]["sAP"] for k in speeds]
        lines.append(f"| {name} | " + " | ".join(_fmt(v) for v in vals) + f" | {_fmt(_avg(vals))} |")
    for metric in ("sAP50", "sAP75"):
        lines += ["", f"## {metric}", "", hdr, sep]
        for key, name in MAIN_ROWS:
            if key not in rows:
                continue
            vals = [rows[key][str(k)][metric] for k in speeds]
            lines.append(f"| {name} | " + " | ".join(_fmt(v) for v in vals) + f" | {_fmt(_avg(vals))} |")
    loss = latency_loss(rows, speeds)
    rec = recovery(rows, speeds)
    lines += ["", "## Latency loss and recovery", "",
              "Latency loss = sAP(RVT_1x, Δ = 0) − sAP(RVT_1x, Δ) in points; recovery fraction = (sAP_m − "
              "sAP_RVT@Δ) / latency loss (1 = all of the loss recovered; – where the loss is ≤ 0).", "", hdr, sep,
              "| Latency loss (points) | " + " | ".join(_fmt(loss[str(k)]) for k in speeds)
              + f" | {_fmt(_avg([loss[str(k)] for k in speeds]))} |"]
    for key, name in MAIN_ROWS:
        if key in rec:
            vals = [rec[key][str(k)] for k in speeds]
            lines.append(f"| recovery: {name} | " + " | ".join(_fmt(v) for v in vals) + f" | {_fmt(_avg(vals))} |")
    if all(k in rows for k, _ in ABLATION_ROWS) and any(float(k) == 1.0 for k in speeds):
        k1 = str(next(k for k in speeds if float(k) == 1.0))
        lines += ["", "## Ablation at 1× (the paper's Table 4 layout)", "", "| Variant | sAP | sAP50 | sAP75 |",
                  "|---|---:|---:|---:|"]
        for key, name in ABLATION_ROWS:
            r = rows[key][k1]
            lines.append(f"| {name} | {_fmt(r['sAP'])} | {_fmt(r['sAP50'])} | {_fmt(r['sAP75'])} |")
    return "\n".join(lines) + "\n"


def _save_fig(fig: Any, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight", metadata={"Software": None})
    atomic_write_bytes(path, buf.getvalue())


def plot_speed_curve(rows: dict, speeds: list[float], path: Path, horizon_ms: float) -> None:
    """sAP vs motion speed per method (the paper's Fig. 4c)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for key, name in MAIN_ROWS:
        if key not in rows:
            continue
        ys = [rows[key][str(k)]["sAP"] for k in speeds]
        ys = [np.nan if y is None else y for y in ys]
        style = "--" if key.endswith("@0") else "-"
        ax.plot(speeds, ys, style, marker="o", label=name)
    ax.set_xlabel("motion speed multiplier k")
    ax.set_ylabel(f"sAP (Δ = {horizon_ms} ms)")
    ax.set_xticks(speeds)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title("Streaming AP vs motion speed")
    _save_fig(fig, path)
    plt.close(fig)


def plot_recovery(rows: dict, speeds: list[float], path: Path) -> None:
    """Recovery fraction of the latency loss per method and speed (grouped bars)."""
    import matplotlib.pyplot as plt

    rec = recovery(rows, speeds)
    keys = [k for k, _ in MAIN_ROWS if k in rec]
    names = dict(MAIN_ROWS)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    width = 0.8 / max(len(keys), 1)
    x = np.arange(len(speeds))
    for i, key in enumerate(keys):
        ys = [rec[key][str(k)] for k in speeds]
        ax.bar(x + i * width, [np.nan if y is None else y for y in ys], width, label=names[key])
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x + width * (len(keys) - 1) / 2, [speed_label(k) for k in speeds])
    ax.set_ylabel("recovery fraction of the latency loss")
    ax.set_title("Latency loss recovered (1 = all)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    _save_fig(fig, path)
    plt.close(fig)
