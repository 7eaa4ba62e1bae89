"""Target selection: which labels are "the" boxes at a query time.

Labels (`BBOX_DTYPE`, sorted by t) are grouped by their timestamp; a *label time* is a timestamp carrying at least
one box, or any ground-truth frame time passed as `frame_times` (frames without objects: their target is the empty
set, which still trains objectness — every anchor is background). Y(τ) is the group of the label time nearest to τ (ties → the earlier one) if it lies within the tolerance
of τ, else there is no target (valid = False). Observation targets are Y(t_k), future targets Y_k⁺ = Y(t_k + Δ).

Targets are float32 arrays (N, 5) = [class, cx, cy, w, h] in px (box centre, size).
"""

from __future__ import annotations

import numpy as np

from chronofuse.io import BBOX_DTYPE
from chronofuse.timegrid import half_spacing, nearest_index
from chronofuse.units import DEFAULT_PERIOD_US


def boxes_to_targets(boxes: np.ndarray) -> np.ndarray:
    """`BBOX_DTYPE` boxes → (N, 5) float32 [class, cx, cy, w, h] px."""
    out = np.empty((boxes.size, 5), dtype=np.float32)
    out[:, 0] = boxes["class_id"]
    out[:, 1] = boxes["x"] + boxes["w"] / 2
    out[:, 2] = boxes["y"] + boxes["h"] / 2
    out[:, 3] = boxes["w"]
    out[:, 4] = boxes["h"]
    return out


def empty_targets() -> np.ndarray:
    return np.zeros((0, 5), dtype=np.float32)


class LabelIndex:
    """Label times of one sequence and nearest-time lookup.

    Args:
        labels: `BBOX_DTYPE`, sorted by t.
        tolerance_us: max |t_label − τ| (µs); None → half the median spacing of label times (one label time:
            `default_tolerance_us`).
        frame_times: every ground-truth frame time (µs), empty frames included (`Sequence.label_times`); None →
            only the label rows' times.
    """

    def __init__(self, labels: np.ndarray, tolerance_us: int | None = None, default_tolerance_us: int = DEFAULT_PERIOD_US // 2,
                 frame_times: np.ndarray | None = None):
        if labels.dtype != BBOX_DTYPE:
            raise ValueError(f"LabelIndex: expected BBOX_DTYPE labels, got {labels.dtype}")
        t = labels["t"].astype(np.int64)
        times = np.unique(t)
        if frame_times is not None:
            times = np.union1d(times, np.asarray(frame_times, dtype=np.int64))
        self.times = times
        # labels sorted → the rows of time i are [starts[i], starts[i + 1]) (empty for frames without boxes)
        self._starts = np.append(np.searchsorted(t, times, side="left"), t.size).astype(np.int64)
        self._labels = labels
        if tolerance_us is None:
            tolerance_us = half_spacing(self.times) if self.times.size >= 2 else int(default_tolerance_us)
        self.tolerance_us = int(tolerance_us)
        self._targets = [boxes_to_targets(labels[self._starts[i]:self._starts[i + 1]]) for i in range(self.times.size)]

    def nearest(self, t_query_us: np.ndarray | int) -> np.ndarray:
        """Index into `times` of the label time nearest to each query (ties → earlier), −1 if none within tolerance."""
        return nearest_index(self.times, t_query_us, self.tolerance_us)

    def targets(self, index: int) -> np.ndarray:
        """(N, 5) targets of label time `index` (a copy); empty for index −1."""
        if index < 0:
            return empty_targets()
        return self._targets[index].copy()

    def boxes(self, index: int) -> np.ndarray:
        """`BBOX_DTYPE` boxes of label time `index`."""
        if index < 0:
            return np.zeros(0, dtype=BBOX_DTYPE)
        return self._labels[self._starts[index]:self._starts[index + 1]]
