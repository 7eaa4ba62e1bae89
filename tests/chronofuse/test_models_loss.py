"""chronofuse.models: SimOTA, YOLOX loss, NMS and post-processing."""

from __future__ import annotations

import math

import pytest
import torch

from chronofuse.models import batched_nms, box_iou_xyxy, build_model, nms
from chronofuse.models.losses import iou_loss
from chronofuse.models.simota import CENTER_RADIUS, box_iou_cxcywh, simota_assign
from chronofuse.models.yolox_head import anchor_grid


# ---------------------------------------------------------------------------------------------- NMS
def _iou_py(a, b) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def _nms_brute(boxes, scores, classes, thr):
    """Reference: repeatedly take the best remaining box, delete same-class boxes overlapping it by > thr."""
    remaining = list(range(len(boxes)))
    keep = []
    while remaining:
        best = max(remaining, key=lambda i: (scores[i], -i))
        keep.append(best)
        remaining = [i for i in remaining if i != best and
                     not (classes[i] == classes[best] and _iou_py(boxes[i], boxes[best]) > thr)]
    return keep


@pytest.mark.parametrize("seed", range(5))
def test_nms_matches_brute_force(seed):
    g = torch.Generator().manual_seed(seed)
    n = 60
    xy = torch.rand(n, 2, generator=g) * 50
    wh = torch.rand(n, 2, generator=g) * 20 + 1
    boxes = torch.cat((xy, xy + wh), 1)
    scores = torch.rand(n, generator=g)
    scores[5] = scores[7]                                    # a tie
    classes = torch.randint(0, 3, (n,), generator=g)
    kept = {}
    for thr in (0.1, 0.3, 0.45, 0.7):
        ref = _nms_brute(boxes.tolist(), scores.tolist(), classes.tolist(), thr)
        assert batched_nms(boxes, scores, classes, thr).tolist() == ref
        ref_agn = _nms_brute(boxes.tolist(), scores.tolist(), [0] * n, thr)
        assert nms(boxes, scores, thr).tolist() == ref_agn
        kept[thr] = (len(ref), len(ref_agn))
    assert kept[0.1][0] > kept[0.1][1] and kept[0.1][1] < n       # the test exercises suppression


def test_nms_edge_cases():
    assert nms(torch.zeros(0, 4), torch.zeros(0), 0.5).numel() == 0
    b = torch.tensor([[0.0, 0, 10, 10], [0, 0, 10, 10], [1, 1, 11, 11]])
    assert nms(b, torch.tensor([0.5, 0.9, 0.1]), 0.5).tolist() == [1]
    assert batched_nms(b, torch.tensor([0.5, 0.9, 0.1]), torch.tensor([0, 1, 1]), 0.5).tolist() == [1, 0]
    iou = box_iou_xyxy(b, b)
    assert abs(float(iou[0, 2]) - 81 / 119) < 1e-6
    with pytest.raises(ValueError):
        nms(torch.zeros(3, 5), torch.zeros(3), 0.5)


# ---------------------------------------------------------------------------------------------- postprocess
def _logit(p: float) -> float:
    return math.log(p / (1 - p))


def test_postprocess_scores_format_threshold_and_nms():
    m = build_model("nano", "rvt")
    out = torch.full((2, 6, 8), -20.0)
    out[..., 2:4] = 10.0
    # element 0: two overlapping boxes of class 1 (one suppressed), one of class 2 overlapping them, one weak box
    rows = [((50, 40, 20, 10), 0.9, 1, 0.8), ((51, 40, 20, 10), 0.8, 1, 0.9), ((50, 41, 20, 10), 0.7, 2, 0.9),
            ((10, 10, 4, 4), 0.2, 0, 0.3)]
    for i, (box, obj, c, p) in enumerate(rows):
        out[0, i, :4] = torch.tensor(box, dtype=torch.float32)
        out[0, i, 4] = _logit(obj)
        out[0, i, 5 + c] = _logit(p)
    dets = m.postprocess(out, conf_threshold=0.1, nms_threshold=0.45)
    assert dets[1].shape == (0, 6)
    d = dets[0]
    assert d.shape == (2, 6)
    # sorted by score: class 2 box (0.63) then the first class-1 box (0.72 > 0.72?) -> compute exactly
    scores = sorted([(0.9 * 0.8, 1, (50, 40)), (0.8 * 0.9, 1, (51, 40)), (0.7 * 0.9, 2, (50, 41))], reverse=True)
    assert d[:, 4].tolist() == pytest.approx([scores[0][0], 0.63], abs=1e-5)
    assert d[:, 5].tolist() == [1.0, 2.0]
    # top-left x, y, w, h
    assert d[1, :4].tolist() == pytest.approx([40.0, 36.0, 20.0, 10.0])
    assert m.postprocess(out, conf_threshold=0.05)[0].shape[0] == 3       # weak box 0.06 now kept
    assert m.postprocess(out, conf_threshold=0.05, max_det=1)[0].shape[0] == 1
    with pytest.raises(ValueError):
        m.postprocess(out, conf_threshold=1.5)
    with pytest.raises(ValueError):
        m.postprocess(out[..., :7])


# ---------------------------------------------------------------------------------------------- SimOTA / loss
def test_iou_loss_and_pairwise_iou():
    a = torch.tensor([[10.0, 10, 4, 4]])
    assert float(iou_loss(a, a)) == pytest.approx(0.0, abs=1e-6)
    b = torch.tensor([[12.0, 10, 4, 4]])          # half overlap: IoU 8 / 24
    assert float(iou_loss(a, b)) == pytest.approx(1 - (1 / 3) ** 2, abs=1e-6)
    assert float(box_iou_cxcywh(a, b)) == pytest.approx(1 / 3, abs=1e-6)
    assert float(iou_loss(a, torch.tensor([[30.0, 30, 4, 4]]))) == pytest.approx(1.0)


def test_simota_assignment_respects_geometry_and_uniqueness():
    grid = anchor_grid([(8, 8), (4, 4), (2, 2)], (8, 16, 32))
    a = grid.shape[0]
    g = torch.Generator().manual_seed(0)
    boxes = torch.cat(((grid[:, :2] + 0.5) * grid[:, 2:3] + torch.randn(a, 2, generator=g),
                       torch.full((a, 2), 16.0)), 1)
    gt = torch.tensor([[20.0, 20, 16, 16], [44, 44, 20, 20], [40, 20, 12, 12]])
    cls = torch.tensor([0, 1, 2])
    res = simota_assign(boxes, torch.zeros(a), torch.zeros(a, 3), grid, gt, cls, 3)
    assert res.num_fg >= 3 and res.fg_mask.sum() == res.num_fg
    assert set(res.matched_gt.tolist()) == {0, 1, 2}                    # every gt got >= 1 anchor (dynamic k >= 1)
    fg = grid[res.fg_mask]
    centers = (fg[:, :2] + 0.5) * fg[:, 2:3]
    d = (centers - gt[res.matched_gt, :2]).abs()
    assert (d < CENTER_RADIUS * fg[:, 2:3]).all()                       # center sampling
    assert torch.equal(res.matched_cls, cls[res.matched_gt])
    ious = box_iou_cxcywh(gt, boxes[res.fg_mask])
    torch.testing.assert_close(res.matched_iou, ious[res.matched_gt, torch.arange(res.num_fg)])
    # no gt, or a gt far outside the image: nothing assigned
    assert simota_assign(boxes, torch.zeros(a), torch.zeros(a, 3), grid, gt[:0], cls[:0], 3).num_fg == 0
    far = torch.tensor([[1000.0, 1000, 5, 5]])
    assert simota_assign(boxes, torch.zeros(a), torch.zeros(a, 3), grid, far, cls[:1], 3).num_fg == 0


def _fixed_batch():
    g = torch.Generator().manual_seed(0)
    x = torch.zeros(2, 20, 64, 64)
    x[0, :, 10:26, 12:30] = torch.randint(1, 6, (20, 16, 18), generator=g).float()
    x[1, :, 34:54, 30:44] = torch.randint(1, 6, (20, 20, 14), generator=g).float()
    targets = [torch.tensor([[0.0, 21.0, 18.0, 18.0, 16.0]]), torch.tensor([[2.0, 37.0, 44.0, 14.0, 20.0]])]
    return x, targets


def test_loss_decreases_on_a_fixed_batch():
    torch.manual_seed(0)
    m = build_model("nano", "chronofuse").train()
    x, targets = _fixed_batch()
    opt = torch.optim.AdamW(m.parameters(), lr=2e-3)
    hist = []
    for _ in range(30):
        out, _ = m(x)
        loss, parts = m.loss(out, targets)
        opt.zero_grad()
        loss.backward()
        opt.step()
        hist.append(parts["loss"])
        assert parts["num_fg"] > 0
    assert sum(hist[-5:]) / 5 < 0.75 * sum(hist[:5]) / 5, hist
    m.use_l1 = True
    out, _ = m(x)
    loss, parts = m.loss(out, targets)
    assert parts["l1"] > 0 and parts["loss"] == pytest.approx(
        parts["iou"] + parts["obj"] + parts["cls"] + parts["l1"], rel=1e-5)


def test_loss_without_targets_and_valid_mask():
    torch.manual_seed(0)
    m = build_model("nano", "ft-only").train()
    x, targets = _fixed_batch()
    out, _ = m(x)
    # no boxes at all: only objectness (all anchors negative), normalised by max(num_fg, 1) = 1
    loss, parts = m.loss(out, [torch.zeros(0, 5), torch.zeros(0, 5)])
    assert parts["iou"] == parts["cls"] == parts["num_fg"] == 0.0 and parts["obj"] > 0
    expected = torch.nn.functional.binary_cross_entropy_with_logits(out[..., 4], torch.zeros_like(out[..., 4]),
                                                                    reduction="sum")
    torch.testing.assert_close(loss, expected)
    # valid=False everywhere: zero loss that still back-propagates (zero) gradients
    loss, parts = m.loss(out, targets, valid=torch.tensor([False, False]))
    assert float(loss.detach()) == 0.0 and parts["loss"] == 0.0
    loss.backward(retain_graph=True)
    assert all(p.grad is not None and float(p.grad.abs().sum()) == 0 for p in m.parameters())
    # a partial mask is the loss of the valid elements alone
    l_mask, p_mask = m.loss(out, targets, valid=torch.tensor([True, False]))
    l_one, p_one = m.loss(out[:1], targets[:1], image_size=(64, 64))
    torch.testing.assert_close(l_mask, l_one)
    assert p_mask == p_one
    # zero-area boxes are ignored
    l_deg, _ = m.loss(out[:1], [torch.cat((targets[0], torch.tensor([[1.0, 5, 5, 0, 3]])))])
    torch.testing.assert_close(l_deg, l_one)


def test_loss_rejects_bad_targets():
    m = build_model("nano", "rvt")
    out, _ = m(torch.zeros(1, 20, 64, 64))
    with pytest.raises(ValueError, match="targets"):
        m.loss(out, [torch.zeros(3, 4)])
    with pytest.raises(ValueError, match="class"):
        m.loss(out, [torch.tensor([[3.0, 5, 5, 4, 4]])])
    with pytest.raises(ValueError, match="non-finite"):
        m.loss(out, [torch.tensor([[0.0, float("nan"), 5, 4, 4]])])
    with pytest.raises(ValueError, match="batch"):
        m.loss(out, [torch.zeros(0, 5)] * 2)
    with pytest.raises(ValueError, match="anchors"):
        m.loss(out, [torch.zeros(0, 5)], image_size=(128, 128))
