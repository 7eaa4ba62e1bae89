"""SimOTA label assignment (YOLOX; the version RVT uses: center-sampling geometry constraint with radius 1.5·stride).

For one image: candidate anchors are those whose cell centre lies within 1.5 strides of some ground-truth centre.
Cost(g, a) = BCE(√(σ(cls)·σ(obj)), onehot(g)) + 3·(−log IoU) + 10⁶·[a not near g]. Each gt g takes its
dynamic_k = max(1, ⌊Σ top-10 IoUs⌋) lowest-cost anchors; an anchor claimed by several gts keeps the cheapest.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

CENTER_RADIUS = 1.5
CANDIDATE_TOPK = 10


def box_iou_cxcywh(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise IoU (N, M) of (N, 4) and (M, 4) boxes in cx, cy, w, h."""
    a_tl, a_br = a[:, None, :2] - a[:, None, 2:] / 2, a[:, None, :2] + a[:, None, 2:] / 2
    b_tl, b_br = b[None, :, :2] - b[None, :, 2:] / 2, b[None, :, :2] + b[None, :, 2:] / 2
    wh = (torch.minimum(a_br, b_br) - torch.maximum(a_tl, b_tl)).clamp(min=0)
    inter = wh[..., 0] * wh[..., 1]
    area_a = (a[:, 2] * a[:, 3])[:, None]
    area_b = (b[:, 2] * b[:, 3])[None, :]
    return inter / (area_a + area_b - inter + 1e-16)


@dataclass
class Assignment:
    """fg_mask (A,) bool; for the fg anchors in anchor order: matched gt index, its class, IoU with that gt."""

    fg_mask: torch.Tensor
    matched_gt: torch.Tensor
    matched_cls: torch.Tensor
    matched_iou: torch.Tensor

    @property
    def num_fg(self) -> int:
        return int(self.matched_gt.numel())


def empty_assignment(num_anchors: int, device: torch.device) -> Assignment:
    z = torch.zeros(0, device=device)
    return Assignment(torch.zeros(num_anchors, dtype=torch.bool, device=device), z.long(), z.long(), z)


@torch.no_grad()
def simota_assign(boxes: torch.Tensor, obj_logits: torch.Tensor, cls_logits: torch.Tensor, grid: torch.Tensor,
                  gt_boxes: torch.Tensor, gt_cls: torch.Tensor, num_classes: int) -> Assignment:
    """Assign anchors of one image.

    boxes (A, 4) decoded cx, cy, w, h px; obj_logits (A,); cls_logits (A, C); grid (A, 3) [gx, gy, stride];
    gt_boxes (G, 4) cx, cy, w, h px; gt_cls (G,) int64.
    """
    num_anchors = boxes.shape[0]
    num_gt = gt_boxes.shape[0]
    if num_gt == 0:
        return empty_assignment(num_anchors, boxes.device)
    stride = grid[:, 2]
    cx = (grid[:, 0] + 0.5) * stride
    cy = (grid[:, 1] + 0.5) * stride
    radius = CENTER_RADIUS * stride
    near = ((cx[None] - gt_boxes[:, 0:1]).abs() < radius[None]) & ((cy[None] - gt_boxes[:, 1:2]).abs() < radius[None])
    cand = near.any(dim=0)
    n_cand = int(cand.sum())
    if n_cand == 0:
        return empty_assignment(num_anchors, boxes.device)
    geometry = near[:, cand]
    ious = box_iou_cxcywh(gt_boxes.float(), boxes[cand].float())
    iou_cost = -torch.log(ious + 1e-8)
    p = (torch.sigmoid(cls_logits[cand].float()) * torch.sigmoid(obj_logits[cand].float())[:, None]).sqrt()
    onehot = F.one_hot(gt_cls, num_classes).float()
    cls_cost = F.binary_cross_entropy(p[None].expand(num_gt, -1, -1), onehot[:, None].expand(-1, n_cand, -1),
                                      reduction="none").sum(-1)
    cost = cls_cost + 3.0 * iou_cost + 1e6 * (~geometry).float()

    k = min(CANDIDATE_TOPK, n_cand)
    dynamic_k = torch.clamp(torch.topk(ious, k, dim=1).values.sum(1).int(), min=1)
    rank = torch.argsort(torch.argsort(cost, dim=1, stable=True), dim=1, stable=True)
    matching = rank < dynamic_k[:, None]                                   # (G, n_cand)
    multi = matching.sum(0) > 1
    if bool(multi.any()):
        best = cost[:, multi].argmin(0)
        matching[:, multi] = False
        matching[best, multi.nonzero(as_tuple=True)[0]] = True
    fg_cand = matching.any(0)
    matched_gt = matching[:, fg_cand].float().argmax(0)
    matched_iou = ious[:, fg_cand].gather(0, matched_gt[None]).squeeze(0)
    fg_mask = torch.zeros(num_anchors, dtype=torch.bool, device=boxes.device)
    fg_mask[cand.nonzero(as_tuple=True)[0][fg_cand]] = True
    return Assignment(fg_mask, matched_gt, gt_cls[matched_gt], matched_iou)
