"""Dataset statistics for `simbench inspect`: per speed and split — sequences, duration, events/s, boxes per
class, object image speed in px/s (median and P90 over consecutive boxes of the same track), and what a detector
and the streaming metric see: the longer box side (px; P10 / P50 / P90 and the share below the detector's 8-px
stride) and the centre shift over the horizon Δ relative to the box (P10 / P50 / P90).

Object speed sample: for two consecutive boxes of one track (sorted by t, Δt > 0), the displacement of the box
centre divided by Δt, in px/s. Shift per Δ: that speed × Δ divided by the longer side of the earlier box (the
displacement between labels Δ apart where the label period is Δ, else its constant-velocity estimate).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.classes import SYNTHETIC_CLASSES
from chronofuse.datasets.simbench import find_sequences
from chronofuse.errors import InputError
from chronofuse.io import EventsReader, load_labels
from chronofuse.units import DEFAULT_PERIOD_US


def track_speeds(boxes: np.ndarray) -> np.ndarray:
    """Centre speeds (px/s) between consecutive boxes of the same ``track_id`` (BBOX_DTYPE, t in µs)."""
    if boxes.size < 2:
        return np.zeros(0)
    order = np.lexsort((boxes["t"], boxes["track_id"]))
    b = boxes[order]
    cx = b["x"].astype(np.float64) + b["w"] / 2.0
    cy = b["y"].astype(np.float64) + b["h"] / 2.0
    same = b["track_id"][1:] == b["track_id"][:-1]
    dt = np.diff(b["t"]).astype(np.float64)
    ok = same & (dt > 0)
    d = np.hypot(np.diff(cx), np.diff(cy))
    return d[ok] / (dt[ok] / 1e6)


def shift_ratios(boxes: np.ndarray, horizon_us: int) -> np.ndarray:
    """|Δcentre| over `horizon_us` divided by the longer box side, per consecutive box pair of a track (see the
    module docstring)."""
    if boxes.size < 2:
        return np.zeros(0)
    order = np.lexsort((boxes["t"], boxes["track_id"]))
    b = boxes[order]
    same = b["track_id"][1:] == b["track_id"][:-1]
    dt = np.diff(b["t"]).astype(np.float64)
    ok = same & (dt > 0)
    speed = np.zeros(dt.size)
    speed[ok] = track_speeds(b)   # track_speeds yields the ok pairs, in this order
    side = np.maximum(b["w"], b["h"]).astype(np.float64)[:-1]
    ok &= side > 0
    return speed[ok] * (horizon_us / 1e6) / side[ok]


def _pcts(v: np.ndarray) -> list[float] | None:
    return [float(x) for x in np.percentile(v, [10, 50, 90])] if v.size else None


def _group_key(seq: Path, root: Path) -> tuple[str, str]:
    parts = seq.resolve().parts
    speed = next((p for p in reversed(parts) if p.startswith("speed_") and p.endswith("x")), "-")
    split = next((p for p in reversed(parts) if p in ("train", "val", "test")), "-")
    return speed, split


def sequence_stats(seq: Path, horizon_us: int = DEFAULT_PERIOD_US) -> dict[str, Any]:
    """Counts of one sequence folder: duration_us, events, boxes_per_class, speeds (px/s samples), sides (longer
    box side, px), shifts (centre shift over `horizon_us` / longer side)."""
    meta: dict[str, Any] = {}
    if (seq / "meta.json").is_file():
        try:
            meta = json.loads((seq / "meta.json").read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{seq / 'meta.json'}: invalid JSON ({exc})") from None
    with EventsReader(seq / "events.h5") as r:
        n = r.num_events
        duration = int(meta.get("duration_us", r.duration_us))
    labels = load_labels(seq / "labels.npy")
    names = meta.get("class_names", list(SYNTHETIC_CLASSES))
    ids, cnt = np.unique(labels["class_id"], return_counts=True)
    per_class = {(names[int(i)] if int(i) < len(names) else str(int(i))): int(c) for i, c in zip(ids, cnt)}
    return {"duration_us": duration, "events": int(n), "boxes_per_class": per_class, "speeds": track_speeds(labels),
            "sides": np.maximum(labels["w"], labels["h"]).astype(np.float64),
            "shifts": shift_ratios(labels, horizon_us)}


def dataset_summary(path: str | Path, horizon_us: int = DEFAULT_PERIOD_US) -> dict[str, dict[str, Any]]:
    """Statistics keyed ``"<speed>/<split>"`` (``-`` where the path has no such level); shifts over `horizon_us`."""
    path = Path(path)
    seqs = find_sequences(path, require=True)
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for s in seqs:
        groups.setdefault(_group_key(s, path), []).append(sequence_stats(s, horizon_us))

    def sort_key(k: tuple[str, str]) -> tuple[float, int, str]:
        sp = k[0][len("speed_"):-1] if k[0].startswith("speed_") else ""
        try:
            v = float(sp)
        except ValueError:
            v = float("inf")
        order = {"train": 0, "val": 1, "test": 2}
        return v, order.get(k[1], 3), k[1]

    out: dict[str, dict[str, Any]] = {}
    for key in sorted(groups, key=sort_key):
        rows = groups[key]
        dur = sum(r["duration_us"] for r in rows) / 1e6
        ev = sum(r["events"] for r in rows)
        per_class: dict[str, int] = {}
        for r in rows:
            for c, v in r["boxes_per_class"].items():
                per_class[c] = per_class.get(c, 0) + v
        sp = np.concatenate([r["speeds"] for r in rows]) if rows else np.zeros(0)
        sides = np.concatenate([r["sides"] for r in rows]) if rows else np.zeros(0)
        shifts = np.concatenate([r["shifts"] for r in rows]) if rows else np.zeros(0)
        out[f"{key[0]}/{key[1]}"] = {
            "sequences": len(rows), "duration_s": dur, "events": ev,
            "events_per_s": ev / dur if dur > 0 else 0.0, "boxes_per_class": per_class,
            "object_speed_px_s": {"median": float(np.median(sp)) if sp.size else None,
                                  "p90": float(np.percentile(sp, 90)) if sp.size else None,
                                  "samples": int(sp.size)},
            "box_side_px": {"p10_p50_p90": _pcts(sides), "below_8px": float((sides < 8).mean()) if sides.size
                            else None, "samples": int(sides.size)},
            "shift_per_horizon": {"horizon_us": int(horizon_us), "p10_p50_p90": _pcts(shifts),
                                  "mean": float(shifts.mean()) if shifts.size else None, "samples": int(shifts.size)},
        }
    return out


def format_summary(summary: dict[str, dict[str, Any]]) -> str:
    """A fixed-width table of `dataset_summary`."""
    head = f"{'speed/split':<22}{'seqs':>6}{'dur s':>9}{'events/s':>12}  {'boxes per class':<36}{'px/s med':>10}" \
           f"{'px/s P90':>10}"
    lines = [head, "-" * len(head)]
    for key, s in summary.items():
        pc = ", ".join(f"{c}={n}" for c, n in sorted(s["boxes_per_class"].items())) or "none"
        sp = s["object_speed_px_s"]
        med = f"{sp['median']:.1f}" if sp["median"] is not None else "-"
        p90 = f"{sp['p90']:.1f}" if sp["p90"] is not None else "-"
        lines.append(f"{key:<22}{s['sequences']:>6}{s['duration_s']:>9.2f}{s['events_per_s']:>12.0f}  {pc:<36}"
                     f"{med:>10}{p90:>10}")
    first = next(iter(summary.values()), None)
    if first is None:
        return "\n".join(lines)
    h_ms = first["shift_per_horizon"]["horizon_us"] / 1000
    head2 = (f"{'speed/split':<22}{'box side px P10/P50/P90':>26}{'< 8 px':>9}"
             f"{f'shift over {h_ms:g} ms / side P10/P50/P90':>42}")
    lines += ["", head2, "-" * len(head2)]
    for key, s in summary.items():
        bs, sh = s["box_side_px"], s["shift_per_horizon"]
        side = "/".join(f"{v:.0f}" for v in bs["p10_p50_p90"]) if bs["p10_p50_p90"] else "-"
        below = f"{100 * bs['below_8px']:.0f} %" if bs["below_8px"] is not None else "-"
        shift = "/".join(f"{v:.2f}" for v in sh["p10_p50_p90"]) if sh["p10_p50_p90"] else "-"
        lines.append(f"{key:<22}{side:>26}{below:>9}{shift:>42}")
    return "\n".join(lines)
