"""chronofuse.eval metrics agree with pycocotools' COCOeval on the same pairs (many random cases)."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from chronofuse.eval import EvalConfig, evaluate_streaming
from chronofuse.io import BBOX_DTYPE


def _boxes(rows):
    a = np.zeros(len(rows), dtype=BBOX_DTYPE)
    for i, r in enumerate(rows):
        a[i] = r
    return a[np.argsort(a["t"], kind="stable")] if len(rows) else a


def random_case(rng: np.random.Generator, n_seq: int = 2, n_frames: int = 12, n_cls: int = 3):
    """Labels on a 20 ms grid (some frames empty), predictions at t = τ (Δ = 0) with jitter, misses, false
    positives, class confusions, rounded scores (ties), some frames with > 100 detections of one class."""
    labels, preds, grids = {}, {}, {}
    for s in range(n_seq):
        grid = np.arange(n_frames, dtype=np.int64) * 20000
        grids[f"s{s}"] = grid
        lab, pr = [], []
        for t in grid.tolist():
            k = int(rng.integers(0, 6)) if rng.random() > 0.2 else 0  # 20% empty frames
            for j in range(k):
                x, y = rng.uniform(0, 300, 2)
                side = rng.choice([8.0, 40.0, 150.0]) * rng.uniform(0.6, 1.4)
                w, h = side, side * rng.uniform(0.5, 2.0)
                c = int(rng.integers(0, n_cls))
                lab.append((t, x, y, w, h, c, j, 1.0))
                if rng.random() < 0.75:
                    cc = c if rng.random() < 0.9 else int(rng.integers(0, n_cls))
                    pr.append((t, x + rng.normal(0, 0.1 * w), y + rng.normal(0, 0.1 * h), w * rng.uniform(0.8, 1.25),
                               h * rng.uniform(0.8, 1.25), cc, 0, round(float(rng.random()), 1)))
            for _ in range(int(rng.integers(0, 4))):  # false positives (also on empty frames)
                x, y = rng.uniform(0, 300, 2)
                pr.append((t, x, y, rng.uniform(5, 80), rng.uniform(5, 80), int(rng.integers(0, n_cls)), 0,
                           round(float(rng.random()), 1)))
            if (s == 0 and t == 60000) or rng.random() < 0.05:  # crowded frame: > maxDets detections of one class
                for _ in range(130):
                    pr.append((t, *rng.uniform(0, 300, 2), *rng.uniform(5, 50, 2), 0, 0, float(rng.random())))
        labels[f"s{s}"] = _boxes(lab)
        preds[f"s{s}"] = _boxes(pr)
    return preds, labels, grids


def reference_pycocotools(preds, labels, grids, class_ids):
    """Independent construction of the same pairs (Δ = 0: frame τ ↔ predictions stamped τ), run by pycocotools."""
    images, gts, dts = [], [], []
    img_id = 0
    for s in sorted(labels):
        for t in grids[s].tolist():
            img_id += 1
            images.append({"id": img_id})
            for b in labels[s][labels[s]["t"] == t]:
                w, h = float(b["w"]), float(b["h"])
                gts.append({"id": len(gts) + 1, "image_id": img_id, "category_id": int(b["class_id"]),
                            "bbox": [float(b["x"]), float(b["y"]), w, h], "area": w * h, "iscrowd": 0})
            for b in preds[s][preds[s]["t"] == t]:
                dts.append({"image_id": img_id, "category_id": int(b["class_id"]),
                            "bbox": [float(b["x"]), float(b["y"]), float(b["w"]), float(b["h"])],
                            "score": float(b["class_confidence"])})
    cats = [{"id": c} for c in class_ids]
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO()
        gt.dataset = {"images": images, "annotations": gts, "categories": cats}
        gt.createIndex()
        dt = gt.loadRes(dts) if dts else COCO()
        if not dts:
            dt.dataset = {"images": images, "annotations": [], "categories": cats}
            dt.createIndex()
        ev = COCOeval(gt, dt, "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return np.array(ev.stats), ev.eval["precision"]


@pytest.mark.parametrize("seed", range(12))
def test_agrees_with_pycocotools(seed):
    rng = np.random.default_rng(seed)
    preds, labels, grids = random_case(rng, n_seq=1 + seed % 3)
    names = ("drone", "bird", "insect")
    ref_stats, ref_prec = reference_pycocotools(preds, labels, grids, [0, 1, 2])
    for engine in ("faster", "pycocotools"):
        res = evaluate_streaming(preds, labels, horizon_us=0, label_times=grids, step_times=grids,
                                 config=EvalConfig(class_names=names, engine=engine))
        np.testing.assert_allclose(res["coco_stats"], ref_stats, rtol=0, atol=1e-9)
        assert res["n_images"] == sum(g.size for g in grids.values())
        for key, i in (("sAP", 0), ("sAP50", 1), ("sAP75", 2), ("AP_small", 3), ("AR100", 8)):
            expect = None if ref_stats[i] < 0 else 100 * ref_stats[i]
            assert (res[key] is None and expect is None) or abs(res[key] - expect) < 1e-7
        for k, name in enumerate(names):
            p = ref_prec[:, :, k, 0, -1]
            expect = 100 * p[p > -1].mean() if (p > -1).any() else None
            got = res["per_class"][name]
            assert (got is None and expect is None) or abs(got - expect) < 1e-7


def test_empty_frames_penalise_false_positives():
    """The full label grid (empty frames included) makes false positives on empty frames count."""
    lab = _boxes([(0, 10, 10, 20, 20, 0, 1, 1.0)])
    pr = _boxes([(0, 10, 10, 20, 20, 0, 0, 0.5), (20000, 50, 50, 20, 20, 0, 0, 0.9)])
    only_rows = evaluate_streaming(pr, lab, horizon_us=0, tolerance_us=0)
    full_grid = evaluate_streaming(pr, lab, horizon_us=0, label_times=np.array([0, 20000]))
    assert only_rows["sAP"] == pytest.approx(100.0)
    assert full_grid["n_images"] == 2 and full_grid["sAP"] < 60.0


def test_frames_without_predictions_count():
    lab = _boxes([(0, 10, 10, 20, 20, 0, 1, 1.0), (20000, 10, 10, 20, 20, 0, 1, 1.0)])
    pr = _boxes([(0, 10, 10, 20, 20, 0, 0, 0.5)])
    res = evaluate_streaming(pr, lab, horizon_us=0, step_times=np.array([0, 20000]))
    assert res["n_images_without_prediction"] == 1 and res["n_images"] == 2
    assert res["AR100"] == pytest.approx(50.0)


def test_bad_inputs():
    lab = _boxes([(0, 10, 10, 20, 20, 0, 1, 1.0)])
    with pytest.raises(ValueError, match="BBOX_DTYPE"):
        evaluate_streaming(np.zeros(3), lab)
    bad = lab.copy()
    bad["x"] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        evaluate_streaming(bad, lab)
    with pytest.raises(ValueError, match="no labels"):
        evaluate_streaming({"other": lab}, {"seq": lab})
    with pytest.raises(ValueError, match="protocol"):
        evaluate_streaming(lab, lab, protocol="nope")
    with pytest.raises(ValueError, match="runtimes"):
        evaluate_streaming(lab, lab, protocol="streaming")
    with pytest.raises(ValueError, match="class id"):
        evaluate_streaming(lab, lab, horizon_us=0, class_names=())
    with pytest.raises(ValueError, match="engine"):
        evaluate_streaming(lab, lab, horizon_us=0, engine="mine")
    with pytest.raises(ValueError, match="no images"):
        evaluate_streaming(lab, lab, horizon_us=33333, images="targeted")   # no step targets a ground-truth time
