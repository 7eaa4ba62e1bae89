"""Greedy non-maximum suppression in plain torch (torchvision's `nms` semantics: keep the highest score, drop every
later box whose IoU with a kept box is > threshold), class-wise via per-class coordinate offsets."""

from __future__ import annotations

import numpy as np
import torch


def box_iou_xyxy(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise IoU (N, M) of x1, y1, x2, y2 boxes (0 where the union is empty)."""
    tl = torch.maximum(a[:, None, :2], b[None, :, :2])
    br = torch.minimum(a[:, None, 2:], b[None, :, 2:])
    wh = (br - tl).clamp(min=0)
    inter = wh[..., 0] * wh[..., 1]
    area_a = ((a[:, 2] - a[:, 0]).clamp(min=0) * (a[:, 3] - a[:, 1]).clamp(min=0))[:, None]
    area_b = ((b[:, 2] - b[:, 0]).clamp(min=0) * (b[:, 3] - b[:, 1]).clamp(min=0))[None, :]
    union = area_a + area_b - inter
    return torch.where(union > 0, inter / union.clamp(min=1e-12), torch.zeros_like(inter))


def nms(boxes: torch.Tensor, scores: torch.Tensor, iou_threshold: float,
        classes: torch.Tensor | None = None) -> torch.Tensor:
    """Indices (int64, on boxes' device) of kept (N, 4) x1y1x2y2 boxes, by decreasing score (ties: lower index
    first). With `classes` (N,), only boxes of the same class suppress each other (class-wise NMS)."""
    if boxes.ndim != 2 or boxes.shape[-1] != 4 or scores.shape != boxes.shape[:1]:
        raise ValueError(f"nms: boxes must be (N, 4) and scores (N,), got {tuple(boxes.shape)}, {tuple(scores.shape)}")
    n = boxes.shape[0]
    if n == 0:
        return torch.zeros(0, dtype=torch.long, device=boxes.device)
    order = torch.argsort(scores, descending=True, stable=True)
    b = boxes[order]
    over = box_iou_xyxy(b, b) > iou_threshold
    if classes is not None:
        c = classes[order]
        over &= c[:, None] == c[None, :]
    over = over.cpu().numpy()
    removed = np.zeros(n, dtype=bool)
    keep = []
    for i in range(n):
        if removed[i]:
            continue
        keep.append(i)
        removed |= over[i]
    return order[torch.as_tensor(keep, dtype=torch.long, device=boxes.device)]


def batched_nms(boxes: torch.Tensor, scores: torch.Tensor, classes: torch.Tensor, iou_threshold: float
                ) -> torch.Tensor:
    """Class-wise NMS: boxes of different classes never suppress each other."""
    return nms(boxes, scores, iou_threshold, classes)
