"""Constant-velocity extrapolation of any detector's outputs (causal).

At step k the detections D_k are associated with the detections D_{k−1} of the previous step (same class, IoU ≥
`iou_threshold`, Hungarian). A matched detection gets the velocity v = (s_k − s_{k−1}) / (t_k − t_{k−1}) of its
state s = [cx, cy, w, h] (px/µs) and is output at ``s_k + v·Δ``; an unmatched one is output unchanged (v = 0).
Output rows keep ``t = t_k``, class and score; ``track_id`` is kept from the input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chronofuse.baselines.association import associate
from chronofuse.baselines.common import empty, iter_steps, to_cxcywh, to_xywh, write_boxes
from chronofuse.errors import InputError
from chronofuse.io import BBOX_DTYPE


@dataclass(frozen=True)
class CVConfig:
    """iou_threshold: minimum IoU between consecutive-step detections to associate them."""

    iou_threshold: float = 0.1


class ConstantVelocity:
    """Online constant-velocity extrapolator: call `step(t_us, detections, horizon_us)` in time order."""

    def __init__(self, config: CVConfig | None = None) -> None:
        self.config = config or CVConfig()
        self.reset()

    def reset(self) -> None:
        self._t: int | None = None
        self._prev = empty()

    def step(self, t_us: int, detections: np.ndarray, horizon_us: int) -> np.ndarray:
        """Extrapolate the detections of step `t_us` by `horizon_us` (returns BBOX_DTYPE, same order, t kept)."""
        if self._t is not None and t_us <= self._t:
            raise InputError(f"constant velocity: steps must increase ({t_us} after {self._t} µs)")
        s = to_cxcywh(detections)
        v = np.zeros_like(s)
        if self._t is not None and self._prev.size and detections.size:
            ia, ib = associate(to_xywh(self._prev), self._prev["class_id"], to_xywh(detections),
                               detections["class_id"], self.config.iou_threshold)
            v[ib] = (s[ib] - to_cxcywh(self._prev)[ia]) / float(t_us - self._t)
        self._t, self._prev = int(t_us), detections.copy()
        return write_boxes(detections, s + v * float(horizon_us))


def cv_sequence(preds: np.ndarray, horizon_us: int, config: CVConfig | None = None,
                step_times: np.ndarray | None = None) -> np.ndarray:
    """Constant-velocity extrapolation of one sequence's predictions (BBOX_DTYPE sorted by t)."""
    cv = ConstantVelocity(config)
    out = [cv.step(t, rows, horizon_us) for t, rows in iter_steps(preds, step_times)]
    return np.concatenate(out, dtype=BBOX_DTYPE) if out else empty()
