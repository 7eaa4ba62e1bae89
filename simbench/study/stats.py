"""Uncertainty of the study's numbers: 95 % sequence-bootstrap intervals of every sAP, its speed average and the
differences the conclusions rest on (paired: every method and speed is resampled with the same test-sequence draws,
and the test set holds the same scenes at every speed, so a draw picks a scene at all speeds at once).

Replicates come from `chronofuse.eval.bootstrap.replicate_aps` (COCO re-accumulated with sequence weights).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from chronofuse.eval import percentile_ci

#: (name, minuend row, subtrahend row): the comparisons of the paper's claims
DIFFERENCES = (
    ("ChronoFuse_1x − RVT_1x", "chronofuse_1x", "rvt_1x"),
    ("ChronoFuse_1x − (RVT_1x + Kalman)", "chronofuse_1x", "rvt_1x+kalman"),
    ("(RVT_1x + Kalman) − RVT_1x", "rvt_1x+kalman", "rvt_1x"),
    ("FT-only_1x − RVT_1x", "ft-only_1x", "rvt_1x"),
    ("ChronoFuse_1x − FT-only_1x", "chronofuse_1x", "ft-only_1x"),
    ("ChronoFuse_1x − ChronoFuse-nores_1x", "chronofuse_1x", "chronofuse-nores_1x"),
    ("ChronoFuse-nores_1x − FT-only_1x", "chronofuse-nores_1x", "ft-only_1x"),
    ("RVT_1x@0 − RVT_1x (latency loss)", "rvt_1x@0", "rvt_1x"),
    ("ChronoFuse_Mix − RVT_Mix", "chronofuse_mix", "rvt_mix"),
    ("ChronoFuse_Mix − ChronoFuse_1x", "chronofuse_mix", "chronofuse_1x"),
    ("RVT_Mix − RVT_1x", "rvt_mix", "rvt_1x"),
    ("ChronoFuse_1x − ChronoFuse_1x@no-past", "chronofuse_1x", "chronofuse_1x@no-past"),
    ("ChronoFuse-nores_1x − ChronoFuse-nores_1x@no-past", "chronofuse-nores_1x", "chronofuse-nores_1x@no-past"),
    ("ChronoFuse_Mix − ChronoFuse_Mix@no-past", "chronofuse_mix", "chronofuse_mix@no-past"),
)


def _ci(v: np.ndarray | None) -> list[float] | None:
    if v is None:
        return None
    ci = percentile_ci(v)
    return None if ci is None else [round(ci[0], 4), round(ci[1], 4)]


def _avg(reps: dict[str, np.ndarray], speeds: list[str]) -> np.ndarray | None:
    if any(reps.get(k) is None for k in speeds):
        return None
    return np.mean([reps[k] for k in speeds], axis=0)


def intervals(replicates: dict[str, dict[str, np.ndarray]], speeds: list[str]) -> dict[str, Any]:
    """{"rows": {row: {speed | "avg": [lo, hi]}}, "differences": {name: {speed | "avg": {"ci": [lo, hi],
    "mean": replicate mean}}}} from {row: {speed: (B,) replicate sAPs}} (percent)."""
    rows: dict[str, dict[str, Any]] = {}
    for key, per in replicates.items():
        rows[key] = {k: _ci(per.get(k)) for k in speeds}
        rows[key]["avg"] = _ci(_avg(per, speeds))
    diffs: dict[str, dict[str, Any]] = {}
    for name, a, b in DIFFERENCES:
        if a not in replicates or b not in replicates:
            continue
        d = {}
        for k in speeds + ["avg"]:
            ra = _avg(replicates[a], speeds) if k == "avg" else replicates[a].get(k)
            rb = _avg(replicates[b], speeds) if k == "avg" else replicates[b].get(k)
            if ra is None or rb is None:
                d[k] = None
                continue
            delta = ra - rb
            d[k] = {"ci": _ci(delta), "mean": round(float(np.nanmean(delta)), 4)}
        diffs[name] = {"a": a, "b": b, **d}
    return {"rows": rows, "differences": diffs}


def ratio_ci(replicates: dict[str, dict[str, np.ndarray]], a: str, b: str, speeds: list[str]) -> list[float] | None:
    """95 % interval of Avg(a) / Avg(b) (e.g. ChronoFuse_Mix / RVT_Mix)."""
    if a not in replicates or b not in replicates:
        return None
    ra, rb = _avg(replicates[a], speeds), _avg(replicates[b], speeds)
    if ra is None or rb is None:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        return _ci(ra / rb)


def recovery_ci(replicates: dict[str, dict[str, np.ndarray]], key: str, speed: str) -> list[float] | None:
    """95 % interval of the recovery fraction (m − RVT@Δ) / (RVT@0 − RVT@Δ) of row `key` at one speed."""
    try:
        m, d, z = replicates[key][speed], replicates["rvt_1x"][speed], replicates["rvt_1x@0"][speed]
    except KeyError:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (m - d) / (z - d)
    return _ci(np.where(z - d > 0, r, np.nan))
