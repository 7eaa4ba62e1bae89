"""YOLOX detection loss on SimOTA assignments (as RVT): 5·IoU loss (1 − IoU²) + objectness BCE (all anchors)
+ IoU-aware class BCE (fg anchors) [+ L1 on raw box outputs, which YOLOX turns on for its last epochs], each sum
normalised by the number of foreground anchors over the batch (min 1)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from chronofuse.models.simota import Assignment, simota_assign

REG_WEIGHT = 5.0


def iou_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-row 1 − IoU² of aligned (N, 4) cx, cy, w, h boxes (YOLOX `IOUloss`, loss_type='iou')."""
    tl = torch.maximum(pred[:, :2] - pred[:, 2:] / 2, target[:, :2] - target[:, 2:] / 2)
    br = torch.minimum(pred[:, :2] + pred[:, 2:] / 2, target[:, :2] + target[:, 2:] / 2)
    en = (tl < br).all(dim=1).to(pred.dtype)
    inter = torch.prod(br - tl, dim=1) * en
    union = torch.prod(pred[:, 2:], 1) + torch.prod(target[:, 2:], 1) - inter
    iou = inter / (union + 1e-16)
    return 1 - iou ** 2


def _check_targets(targets, batch: int, num_classes: int, device) -> list[torch.Tensor]:
    if len(targets) != batch:
        raise ValueError(f"loss: got {len(targets)} target tensors for a batch of {batch}")
    out = []
    for b, t in enumerate(targets):
        t = torch.as_tensor(t, dtype=torch.float32, device=device)
        if t.numel() == 0:
            t = t.reshape(0, 5)
        if t.ndim != 2 or t.shape[1] != 5:
            raise ValueError(f"loss: targets[{b}] must be (N, 5) [class_id, cx, cy, w, h], got {tuple(t.shape)}")
        if not bool(torch.isfinite(t).all()):
            raise ValueError(f"loss: targets[{b}] has non-finite values")
        cls = t[:, 0]
        if bool(((cls < 0) | (cls >= num_classes) | (cls != cls.round())).any()):
            raise ValueError(f"loss: targets[{b}] class ids must be integers in [0, {num_classes})")
        out.append(t[(t[:, 3] > 0) & (t[:, 4] > 0)])    # zero-area boxes cannot be matched: dropped
    return out


def yolox_loss(outputs: torch.Tensor, grid: torch.Tensor, targets, num_classes: int,
               valid: torch.Tensor | None = None, use_l1: bool = False) -> tuple[torch.Tensor, dict[str, float]]:
    """outputs (B, A, 5 + C) as the head gives; grid (A, 3); targets list of B (N_b, 5) [cls, cx, cy, w, h] px;
    valid (B,) bool (False → no loss from that element). Returns (loss, parts) with parts iou (weighted), obj, cls,
    l1, num_fg (foreground anchors per ground-truth box)."""
    outputs = outputs.float()     # the loss is computed in fp32, also under autocast
    bsz, num_anchors, nch = outputs.shape
    if nch != 5 + num_classes or grid.shape[0] != num_anchors:
        raise ValueError(f"loss: outputs {tuple(outputs.shape)} do not match {num_classes} classes / "
                         f"{grid.shape[0]} anchors")
    tg = _check_targets(targets, bsz, num_classes, outputs.device)
    if valid is None:
        keep = list(range(bsz))
    else:
        valid = torch.as_tensor(valid, dtype=torch.bool).reshape(-1).cpu()
        if valid.numel() != bsz:
            raise ValueError(f"loss: valid has {valid.numel()} entries for a batch of {bsz}")
        keep = valid.nonzero(as_tuple=True)[0].tolist()
    if not keep:
        zero = outputs.sum() * 0.0    # keeps the graph: every parameter receives a (zero) gradient under DDP
        return zero, {"loss": 0.0, "iou": 0.0, "obj": 0.0, "cls": 0.0, "l1": 0.0, "num_fg": 0.0}

    reg_p, reg_t, cls_p, cls_t, obj_p, obj_t, l1_p, l1_t = [], [], [], [], [], [], [], []
    num_fg = 0
    num_gt = 0
    for b in keep:
        out = outputs[b]
        t = tg[b]
        a: Assignment = simota_assign(out[:, :4].detach(), out[:, 4].detach(), out[:, 5:].detach(), grid,
                                      t[:, 1:5], t[:, 0].long(), num_classes)
        num_fg += a.num_fg
        num_gt += t.shape[0]
        obj_p.append(out[:, 4])
        obj_t.append(a.fg_mask.to(out.dtype))
        if a.num_fg:
            fg = out[a.fg_mask]
            gt = t[a.matched_gt, 1:5]
            reg_p.append(fg[:, :4])
            reg_t.append(gt)
            cls_p.append(fg[:, 5:])
            cls_t.append(F.one_hot(a.matched_cls, num_classes).to(out.dtype) * a.matched_iou[:, None].to(out.dtype))
            if use_l1:
                g = grid[a.fg_mask]
                s = g[:, 2:3]
                l1_p.append(torch.cat((fg[:, :2] / s - g[:, :2], torch.log(fg[:, 2:4].clamp(min=1e-12) / s)), 1))
                l1_t.append(torch.cat((gt[:, :2] / s - g[:, :2], torch.log(gt[:, 2:4] / s + 1e-8)), 1))
    denom = max(num_fg, 1)
    loss_obj = F.binary_cross_entropy_with_logits(torch.cat(obj_p), torch.cat(obj_t), reduction="sum") / denom
    if reg_p:
        loss_iou = REG_WEIGHT * iou_loss(torch.cat(reg_p), torch.cat(reg_t)).sum() / denom
        loss_cls = F.binary_cross_entropy_with_logits(torch.cat(cls_p), torch.cat(cls_t), reduction="sum") / denom
    else:
        loss_iou = loss_cls = outputs.sum() * 0.0
    loss_l1 = (F.l1_loss(torch.cat(l1_p), torch.cat(l1_t), reduction="sum") / denom) if l1_p \
        else outputs.new_zeros(())
    loss = loss_iou + loss_obj + loss_cls + loss_l1
    parts = {"loss": float(loss.detach()), "iou": float(loss_iou.detach()), "obj": float(loss_obj.detach()),
             "cls": float(loss_cls.detach()), "l1": float(loss_l1.detach()),
             "num_fg": num_fg / max(num_gt, 1)}
    return loss, parts
