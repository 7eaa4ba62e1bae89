"""Nearest-time lookup on a sorted grid of times (int64 µs): the one statement of "the time nearest to t within
a tolerance (half a period by default)", used by the training targets (`chronofuse.data.LabelIndex`), the
evaluation's pairing (`chronofuse.eval.pairing`) and the targeted-frame scoring (`chronofuse.eval.targeted`)."""

from __future__ import annotations

import numpy as np

__all__ = ["half_spacing", "nearest_index"]


def half_spacing(times: np.ndarray) -> int:
    """Half the median spacing of the sorted `times` (µs, rounded down); 0 for fewer than two times."""
    times = np.asarray(times, dtype=np.int64)
    if times.size < 2:
        return 0
    return int(np.median(np.diff(times)) // 2)


def nearest_index(times: np.ndarray, queries: np.ndarray | int, tolerance_us: int) -> np.ndarray:
    """Index into the sorted `times` (µs) of the time nearest to each query (µs), or −1 where the nearest one is
    more than `tolerance_us` away. Ties go to the earlier time. Returns int64, one entry per query."""
    times = np.asarray(times, dtype=np.int64)
    q = np.atleast_1d(np.asarray(queries, dtype=np.int64))
    out = np.full(q.shape, -1, dtype=np.int64)
    if times.size == 0 or q.size == 0:
        return out
    i = np.searchsorted(times, q, side="left")          # times[i-1] < q <= times[i]
    left = np.clip(i - 1, 0, times.size - 1)
    right = np.clip(i, 0, times.size - 1)
    dl = np.abs(q - times[left])
    dr = np.abs(times[right] - q)
    pick = np.where(dr < dl, right, left)
    ok = np.minimum(dl, dr) <= int(tolerance_us)
    out[ok] = pick[ok]
    return out
