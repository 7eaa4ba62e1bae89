"""Study outputs: ``table.md`` (the paper's Table 3 / Table 4 format) and the two figures."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.fileio import atomic_write_bytes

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
#: the fusion diagnostic: each fusion model next to itself with the cached pyramid replaced by the present one
NO_PAST_ROWS = (("chronofuse_1x", "ChronoFuse_1x"), ("chronofuse_1x@no-past", "ChronoFuse_1x@no-past"),
                ("chronofuse-nores_1x", "ChronoFuse-nores_1x"),
                ("chronofuse-nores_1x@no-past", "ChronoFuse-nores_1x@no-past"),
                ("chronofuse_mix", "ChronoFuse_Mix"), ("chronofuse_mix@no-past", "ChronoFuse_Mix@no-past"))
ABLATION_ROWS = (("ft-only_1x", "FT-only (future targets, no fusion)"),
                 ("chronofuse-nores_1x", "ChronoFuse-nores (F̃ = R)"),
                 ("chronofuse_1x", "ChronoFuse (F̃ = F + R)"))


#: how the preamble names a preset's data source (`simbench.study.presets.SOURCES`)
_SOURCE_TEXT = {"rollouts": " (data: pursuit rollouts of `Intercept-v0` from the interceptor's camera, "
                            "`simbench intercept-rollouts`)"}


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


def _ci_txt(ci: Any) -> str:
    return "" if not ci else f" [{ci[0]:.1f}, {ci[1]:.1f}]"


def _cells(rows: dict, key: str, speeds: list[float], metric: str, cis: dict | None) -> str:
    vals = [rows[key][str(k)].get(metric) for k in speeds]
    ci = (cis or {}).get(key, {}) if metric == "sAP" else {}
    cells = [_fmt(v) + _ci_txt(ci.get(str(k))) for v, k in zip(vals, speeds)]
    return " | ".join(cells) + f" | {_fmt(_avg(vals))}{_ci_txt(ci.get('avg'))} |"


def _header(speeds: list[float]) -> list[str]:
    """The header and separator rows of a per-speed table (one column per speed, then Avg)."""
    return ["| Method | " + " | ".join(speed_label(k) for k in speeds) + " | Avg |",
            "|---|" + "---:|" * (len(speeds) + 1)]


def _preamble(meta: dict[str, Any], cis: dict | None, resamples: Any) -> list[str]:
    """Title, what was run (preset, scene, size, hardware, command) and the evaluation settings."""
    subset = (f" The test set here is a subset: the first {meta['test_sequences']} sequences of the full preset's "
              "test set." if meta.get("test_subset") else "")
    brackets = (f" Brackets: 95 % interval, paired bootstrap over test sequences ({resamples} resamples)."
                if cis else "")
    return [f"# Motion-speed robustness (sAP, Δ = {meta['horizon_ms']} ms)", "",
            f"Preset `{meta['preset']}`{_SOURCE_TEXT.get(meta.get('source', 'generate'), '')}; scene "
            f"`{meta['scene']}` at {meta['resolution']}; model size "
            f"`{meta['size']}`; hardware: {meta['hardware']}. Regenerate: `{meta['command']}`.", "",
            f"Predictions kept at score ≥ {meta.get('score_cut', 0.1):g} after class-wise NMS at IoU "
            f"{meta.get('nms_iou', 0.45):g} (chosen on validation when training); {meta.get('test_sequences', '?')} "
            f"test sequences per speed (the same scenes at every speed).{subset}{brackets}"]


def _metric_sections(rows: dict, speeds: list[float], cis: dict | None) -> list[str]:
    """sAP (with intervals), sAP50 and class-agnostic sAP of every main row."""
    lines = ["", "## sAP (COCO AP@.50:.95 against ground truth at t_k + Δ, percent)", "", *_header(speeds)]
    lines += [f"| {name} | " + _cells(rows, key, speeds, "sAP", cis) for key, name in MAIN_ROWS if key in rows]
    for metric, title in (("sAP50", "sAP50"), ("sAP_agnostic", "Class-agnostic sAP (drone and bird merged)")):
        lines += ["", f"## {title}", "", *_header(speeds)]
        lines += [f"| {name} | " + _cells(rows, key, speeds, metric, None) for key, name in MAIN_ROWS
                  if key in rows and metric in rows[key][str(speeds[0])]]
    return lines


def _recovery_cell(v: float | None, ci: Any) -> str:
    return _fmt(v) + ("" if not ci else f" [{ci[0]:.2f}, {ci[1]:.2f}]")


def _recovery_section(rows: dict, speeds: list[float], rec_ci: dict) -> list[str]:
    """Latency loss of RVT_1x per speed and each method's recovery fraction (with intervals)."""
    loss = latency_loss(rows, speeds)
    lines = ["", "## Latency loss and recovery", "",
             "Latency loss = sAP(RVT_1x, Δ = 0) − sAP(RVT_1x, Δ) in points; recovery fraction = (sAP_m − "
             "sAP_RVT@Δ) / latency loss (1 = all of the loss recovered; – where the loss is ≤ 0).", "",
             *_header(speeds),
             "| Latency loss (points) | " + " | ".join(_fmt(loss[str(k)]) for k in speeds)
             + f" | {_fmt(_avg([loss[str(k)] for k in speeds]))} |"]
    rec = recovery(rows, speeds)
    for key, name in MAIN_ROWS:
        if key in rec:
            vals = [rec[key][str(k)] for k in speeds]
            ci = rec_ci.get(key, {})
            lines.append(f"| recovery: {name} | " + " | ".join(_recovery_cell(v, ci.get(str(k)))
                                                             for v, k in zip(vals, speeds))
                         + f" | {_fmt(_avg(vals))} |")
    return lines


def _no_past_section(rows: dict, speeds: list[float], cis: dict | None) -> list[str]:
    """The fusion diagnostic (`@no-past` rows), when any was scored."""
    if not any(k in rows for k, _ in NO_PAST_ROWS[1::2]):
        return []
    lines = ["", "## Does the fusion module use the past?", "",
             "`@no-past`: the same model with its cached pyramid H_k replaced by the present one F_k at every "
             "step (the recurrent state kept). A difference whose interval contains 0 says the module ignores "
             "the past.", "", *_header(speeds)]
    return lines + [f"| {name} | " + _cells(rows, key, speeds, "sAP", cis) for key, name in NO_PAST_ROWS
                    if key in rows]


def _mix_ratio(rows: dict, speeds: list[float]) -> float | None:
    """Avg sAP of ChronoFuse_Mix over Avg sAP of RVT_Mix; None where a row or a value is missing."""
    m, r = rows.get("chronofuse_mix"), rows.get("rvt_mix")
    if not (m and r):
        return None
    am, ar = _avg([m[str(k)]["sAP"] for k in speeds]), _avg([r[str(k)]["sAP"] for k in speeds])
    return None if am is None or not ar else am / ar


def _ratio_mix_line(rows: dict, speeds: list[float], ratio_ci: Any) -> list[str]:
    """Avg sAP of ChronoFuse_Mix over RVT_Mix with its interval, where both rows and the interval exist."""
    ratio = _mix_ratio(rows, speeds)
    if not ratio_ci or ratio is None:
        return []
    lo, hi = ratio_ci
    return ["", f"Avg sAP ratio ChronoFuse_Mix / RVT_Mix: {ratio:.2f} [{lo:.2f}, {hi:.2f}]."]


def _differences_section(rows: dict, speeds: list[float], unc: dict[str, Any]) -> list[str]:
    """The paired differences the conclusions rest on (mean and interval per speed and Avg), then the Mix ratio."""
    diffs = unc.get("differences")
    if not diffs:
        return []
    lines = ["", "## Differences (sAP points, 95 % paired-bootstrap interval)", "",
             "A difference whose interval contains 0 is not resolved by this test set.", "", *_header(speeds)]
    for name, d in diffs.items():
        cells = ["–" if d.get(k) is None else f"{d[k]['mean']:+.2f}{_ci_txt(d[k]['ci'])}"
                 for k in [str(k) for k in speeds] + ["avg"]]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines + _ratio_mix_line(rows, speeds, unc.get("ratio_mix"))


def _ablation_section(rows: dict, speeds: list[float], cis: dict | None) -> list[str]:
    """The 1× ablation in the paper's Table 4 layout, when every ablation row and the 1× speed exist."""
    if not (all(k in rows for k, _ in ABLATION_ROWS) and any(float(k) == 1.0 for k in speeds)):
        return []
    k1 = str(next(k for k in speeds if float(k) == 1.0))
    lines = ["", "## Ablation at 1× (the paper's Table 4 layout)", "", "| Variant | sAP | sAP50 | sAP75 |",
             "|---|---:|---:|---:|"]
    for key, name in ABLATION_ROWS:
        r = rows[key][k1]
        ci = (cis or {}).get(key, {}).get(k1)
        lines.append(f"| {name} | {_fmt(r['sAP'])}{_ci_txt(ci)} | {_fmt(r['sAP50'])} | {_fmt(r['sAP75'])} |")
    return lines


#: the full preset's goals (docs/STUDY.md): (text, kind, what, speed "1" | "avg", threshold). Kinds: ``row`` (a
#: row's sAP ≥ threshold), ``recovery`` (a row's recovery fraction ≥ threshold), ``ratio`` (ChronoFuse_Mix / RVT_Mix
#: on Avg ≥ threshold), ``diff`` (a paired difference of `simbench.study.stats.DIFFERENCES` whose interval lies
#: above 0).
TARGETS = (
    ("zero-delay RVT_1x ≥ 40 sAP at 1×", "row", "rvt_1x@0", "1", 40.0),
    ("ChronoFuse_1x − (RVT_1x + Kalman) > 0 beyond its interval at 1×", "diff",
     "ChronoFuse_1x − (RVT_1x + Kalman)", "1", 0.0),
    ("ChronoFuse_1x − (RVT_1x + Kalman) > 0 beyond its interval on Avg", "diff",
     "ChronoFuse_1x − (RVT_1x + Kalman)", "avg", 0.0),
    ("ChronoFuse_1x recovers ≥ 50 % of the 1× latency loss", "recovery", "chronofuse_1x", "1", 0.5),
    ("ChronoFuse_Mix / RVT_Mix ≥ 1.5 on Avg", "ratio", "", "avg", 1.5),
    ("ChronoFuse_1x − FT-only_1x > 0 beyond its interval on Avg", "diff", "ChronoFuse_1x − FT-only_1x", "avg", 0.0),
    ("ChronoFuse_1x − ChronoFuse-nores_1x > 0 beyond its interval on Avg", "diff",
     "ChronoFuse_1x − ChronoFuse-nores_1x", "avg", 0.0),
    ("ChronoFuse_1x − ChronoFuse_1x@no-past > 0 beyond its interval on Avg", "diff",
     "ChronoFuse_1x − ChronoFuse_1x@no-past", "avg", 0.0),
)
#: presets whose table carries the targets section
TARGET_PRESETS = ("full",)


def _speed_key(speeds: list[float], which: str) -> str | None:
    """The record's key of speed 1× (``"1.0"``) or ``"avg"``; None when the run has no 1× speed."""
    if which == "avg":
        return "avg"
    return next((str(k) for k in speeds if float(k) == float(which)), None)


def _target_value(rows: dict, speeds: list[float], unc: dict[str, Any], kind: str, what: str, k: str
                  ) -> tuple[float | None, Any]:
    """(point value, 95 % interval) of one target's quantity; (None, None) where the record lacks it."""
    if kind == "row":
        if what not in rows:
            return None, None
        vals = [rows[what][str(s)]["sAP"] for s in speeds]
        v = _avg(vals) if k == "avg" else rows[what][k]["sAP"]
        return v, (unc.get("rows") or {}).get(what, {}).get(k)
    if kind == "recovery":
        v = recovery(rows, speeds).get(what, {}).get(k) if k != "avg" else None
        return v, unc.get("recovery", {}).get(what, {}).get(k)
    if kind == "ratio":
        return _mix_ratio(rows, speeds), unc.get("ratio_mix")
    d = (unc.get("differences") or {}).get(what, {}).get(k)
    return (None, None) if not d else (d["mean"], d["ci"])


def _targets_section(rows: dict, speeds: list[float], meta: dict[str, Any], unc: dict[str, Any]) -> list[str]:
    """Each goal of the full preset: the number, its 95 % interval and met / missed (`TARGETS`)."""
    if meta.get("preset") not in TARGET_PRESETS:
        return []
    lines = ["", "## Targets", "",
             "Thresholds are met by the point value; differences (the mean of the paired bootstrap replicates, as "
             "in the differences section) are met when their whole 95 % interval lies above 0.", "",
             "| Target | Value [95 % interval] | Verdict |", "|---|---:|---|"]
    for text, kind, what, which, thr in TARGETS:
        k = _speed_key(speeds, which)
        v, ci = (None, None) if k is None else _target_value(rows, speeds, unc, kind, what, k)
        if v is None:
            lines.append(f"| {text} | – | not measured |")
            continue
        digits = 2
        cell = f"{v:+.{digits}f}" if kind == "diff" else f"{v:.{digits}f}"
        cell += "" if not ci else f" [{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"
        if kind == "diff":
            verdict = "not measured (no interval)" if not ci else ("met" if ci[0] > thr else "missed")
        else:
            verdict = "met" if v >= thr else "missed"
            if ci and ci[0] < thr <= ci[1]:
                verdict += " (the interval spans the threshold)"
        lines.append(f"| {text} | {cell} | {verdict} |")
    return lines


def table_md(rows: dict, speeds: list[float], meta: dict[str, Any], uncertainty: dict[str, Any] | None = None) -> str:
    """The markdown report: main sAP table (with 95 % intervals), sAP50, class-agnostic sAP, latency loss and
    recovery, the fusion diagnostic, the differences the conclusions rest on, 1× ablation and, for the full
    preset, its targets with verdicts."""
    unc = uncertainty or {}
    cis = unc.get("rows")
    lines = (_preamble(meta, cis, unc.get("resamples")) + _metric_sections(rows, speeds, cis)
             + _recovery_section(rows, speeds, unc.get("recovery", {})) + _no_past_section(rows, speeds, cis)
             + _differences_section(rows, speeds, unc) + _ablation_section(rows, speeds, cis)
             + _targets_section(rows, speeds, meta, unc))
    return "\n".join(lines) + "\n"


def rewrite_table(out: Path) -> str:
    """Re-render ``OUT/table.md`` from ``OUT/results.json`` (the same record, this checkout's report code);
    returns the text. Raises `chronofuse.errors.InputError` on a missing or unreadable record."""
    import json

    from chronofuse.errors import InputError

    path = Path(out) / "results.json"
    try:
        record = json.loads(path.read_text())
        rows, speeds, meta = record["rows"], record["speeds"], record["meta"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise InputError(f"{path}: not a study record ({e})") from None
    try:
        text = table_md(rows, speeds, meta, record.get("uncertainty"))
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise InputError(f"{path}: incomplete study record ({type(e).__name__}: {e})") from None
    atomic_write_bytes(Path(out) / "table.md", text.encode())
    return text


def _save_fig(fig: Any, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight", metadata={"Software": None})
    atomic_write_bytes(path, buf.getvalue())


def plot_speed_curve(rows: dict, speeds: list[float], path: Path, horizon_ms: float,
                     cis: dict | None = None) -> None:
    """sAP vs motion speed per method (the paper's Fig. 4c), with 95 % interval bars where `cis` is given."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    n = sum(1 for key, _ in MAIN_ROWS if key in rows)
    for i, (key, name) in enumerate((k, nm) for k, nm in MAIN_ROWS if k in rows):
        ys = np.array([np.nan if rows[key][str(k)]["sAP"] is None else rows[key][str(k)]["sAP"] for k in speeds])
        xs = np.asarray(speeds, float) + (i - (n - 1) / 2) * 0.025   # small dodge so the bars stay readable
        style = "--" if key.endswith("@0") else "-"
        ci = (cis or {}).get(key)
        if ci and all(ci.get(str(k)) for k in speeds):
            lo = np.array([ci[str(k)][0] for k in speeds])
            hi = np.array([ci[str(k)][1] for k in speeds])
            ax.errorbar(xs, ys, yerr=[np.maximum(ys - lo, 0), np.maximum(hi - ys, 0)], fmt=style, marker="o",
                        capsize=2, lw=1.2, ms=4, label=name)
        else:
            ax.plot(xs, ys, style, marker="o", label=name)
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


def _series(rows: list[dict], column: str) -> list[tuple[int, float]]:
    return [(int(r["step"]), float(r[column])) for r in rows if r.get(column)]


def plot_curves(runs_dir: Path, path: Path) -> None:
    """Learning curves of every training run under `runs_dir` (``<run>/log.csv``) against the step within the
    run: training loss, validation loss (future targets for every variant) and validation sAP (at the run's target
    horizon; dotted: ``val_sAP_nopast``, the fusion models with their past removed)."""
    import matplotlib.pyplot as plt

    from chronofuse.train import read_log

    runs = sorted(p.parent for p in Path(runs_dir).glob("*/log.csv"))
    if not runs:
        return
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for run in runs:
        rows = read_log(run / "log.csv")
        for ax, column, style in ((axes[0], "train_loss", {"lw": 1}), (axes[1], "val_loss", {"marker": "o", "ms": 3}),
                                  (axes[2], "val_sAP", {"marker": "o", "ms": 3})):
            pts = _series(rows, column)
            if pts:
                line, = ax.plot(*zip(*pts), label=run.name, **style)
                nopast = _series(rows, "val_sAP_nopast") if column == "val_sAP" else []
                if nopast:
                    ax.plot(*zip(*nopast), ls=":", color=line.get_color(), marker="x", ms=3)
    for ax, title in zip(axes, ("training loss (own targets)", "validation loss (future targets)",
                                "validation sAP (%; dotted: @no-past)")):
        ax.set_xlabel("step (within the run)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    _save_fig(fig, path)
    plt.close(fig)
