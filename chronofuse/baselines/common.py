"""Helpers shared by the extrapolation baselines: box <-> state conversion, per-step iteration."""

from __future__ import annotations

from typing import Iterator

import numpy as np

from chronofuse.io import BBOX_DTYPE


def to_cxcywh(b: np.ndarray) -> np.ndarray:
    """BBOX_DTYPE rows → (N, 4) float64 [cx, cy, w, h] px."""
    x, y, w, h = (b[f].astype(np.float64) for f in ("x", "y", "w", "h"))
    return np.stack([x + 0.5 * w, y + 0.5 * h, w, h], axis=1)


def to_xywh(b: np.ndarray) -> np.ndarray:
    return np.stack([b[f].astype(np.float64) for f in ("x", "y", "w", "h")], axis=1)


def write_boxes(src: np.ndarray, cxcywh: np.ndarray, track_id: np.ndarray | None = None) -> np.ndarray:
    """Copy of `src` rows (t, class, score kept) with the boxes replaced by `cxcywh` (w, h clipped at 0)."""
    out = src.copy()
    w = np.maximum(cxcywh[:, 2], 0.0)
    h = np.maximum(cxcywh[:, 3], 0.0)
    out["x"] = cxcywh[:, 0] - 0.5 * w
    out["y"] = cxcywh[:, 1] - 0.5 * h
    out["w"] = w
    out["h"] = h
    if track_id is not None:
        out["track_id"] = track_id
    return out


def iter_steps(preds: np.ndarray, step_times: np.ndarray | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """(t_k µs, rows of step k) in time order; `step_times` adds steps without rows (empty arrays)."""
    t = preds["t"]
    steps = np.unique(t) if step_times is None else np.union1d(np.asarray(step_times, np.int64), np.unique(t))
    lo = np.searchsorted(t, steps, side="left")
    hi = np.searchsorted(t, steps, side="right")
    for tk, a, b in zip(steps.tolist(), lo.tolist(), hi.tolist()):
        yield int(tk), preds[a:b]


def empty() -> np.ndarray:
    return np.zeros(0, dtype=BBOX_DTYPE)
