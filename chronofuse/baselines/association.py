"""IoU association of boxes between two sets (Hungarian, scipy.optimize.linear_sum_assignment)."""

from __future__ import annotations

import numpy as np


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box of `a` (N, 4 x, y, w, h px) with every box of `b` (M, 4); zero-area unions give 0."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    ax0, ay0, ax1, ay1 = a[:, 0:1], a[:, 1:2], a[:, 0:1] + a[:, 2:3], a[:, 1:2] + a[:, 3:4]
    bx0, by0, bx1, by1 = b[:, 0], b[:, 1], b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]
    iw = np.clip(np.minimum(ax1, bx1) - np.maximum(ax0, bx0), 0.0, None)
    ih = np.clip(np.minimum(ay1, by1) - np.maximum(ay0, by0), 0.0, None)
    inter = iw * ih
    union = a[:, 2:3] * a[:, 3:4] + b[:, 2] * b[:, 3] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def associate(a_xywh: np.ndarray, a_cls: np.ndarray, b_xywh: np.ndarray, b_cls: np.ndarray,
              iou_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Optimal one-to-one matching maximising total IoU among same-class pairs with IoU ≥ `iou_threshold`.

    Returns (indices into a, indices into b) of the matched pairs, sorted by the index into b.
    """
    if len(a_xywh) == 0 or len(b_xywh) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    # imported here, not at module level: scipy.optimize is the costliest import of `chronofuse.baselines`, which
    # every simbench environment imports (its scoring), while only a tracker's association step needs it
    from scipy.optimize import linear_sum_assignment

    iou = iou_matrix(a_xywh, b_xywh)
    ok = (np.asarray(a_cls)[:, None] == np.asarray(b_cls)[None, :]) & (iou >= iou_threshold) & (iou > 0)
    cost = np.where(ok, 1.0 - iou, 1e6)
    ia, ib = linear_sum_assignment(cost)
    keep = ok[ia, ib]
    ia, ib = ia[keep], ib[keep]
    o = np.argsort(ib)
    return ia[o].astype(np.int64), ib[o].astype(np.int64)
