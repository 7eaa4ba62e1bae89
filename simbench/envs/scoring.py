"""Per-step score of StreamingDetection-v0: F1 at an IoU threshold of detections against the ground truth."""

from __future__ import annotations

import numpy as np

from chronofuse.baselines import iou_matrix


def f1_at_iou(pred: np.ndarray, gt: np.ndarray, iou_threshold: float = 0.5) -> tuple[float, int, int, int]:
    """F1 of `pred` against `gt` (both BBOX_DTYPE): greedy matching in descending score, each prediction to the
    unmatched same-class ground-truth box of highest IoU ≥ `iou_threshold` (COCO's rule). Returns
    (F1, TP, FP, FN); F1 = 2TP / (2TP + FP + FN), and 1.0 when both are empty."""
    if pred.size == 0 and gt.size == 0:
        return 1.0, 0, 0, 0
    used = np.zeros(gt.size, bool)
    tp = 0
    if pred.size and gt.size:
        iou = iou_matrix(np.stack([pred["x"], pred["y"], pred["w"], pred["h"]], 1),
                         np.stack([gt["x"], gt["y"], gt["w"], gt["h"]], 1))
        iou[pred["class_id"][:, None] != gt["class_id"][None, :]] = 0.0
        for i in np.argsort(-pred["class_confidence"], kind="stable"):
            cand = np.where(used, -1.0, iou[i])
            j = int(np.argmax(cand))
            if cand[j] >= iou_threshold:
                used[j] = True
                tp += 1
    fp, fn = int(pred.size - tp), int(gt.size - tp)
    return 2 * tp / (2 * tp + fp + fn), tp, fp, fn
