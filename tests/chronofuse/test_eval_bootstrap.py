"""Sequence-bootstrap AP (`chronofuse.eval.bootstrap`) against pycocotools: identity weights give COCO's AP, integer
weights give COCOeval on a dataset with those images duplicated; intervals cover and are paired."""

import numpy as np
import pytest

from chronofuse.eval.bootstrap import (
    coco_matches,
    percentile_ci,
    replicate_aps,
    resample_draws,
    sequence_weights,
    weighted_ap,
)
from chronofuse.eval.coco import build_coco_datasets, run_cocoeval


def _random_case(seed: int, n_img: int = 30, n_cls: int = 3):
    rng = np.random.default_rng(seed)
    gt_b, gt_c, gt_i, dt_b, dt_c, dt_i, dt_s = [], [], [], [], [], [], []
    for i in range(1, n_img + 1):
        for _ in range(rng.integers(0, 4)):
            b = np.r_[rng.uniform(0, 80, 2), rng.uniform(4, 40, 2)]
            c = int(rng.integers(0, n_cls))
            gt_b.append(b), gt_c.append(c), gt_i.append(i)
            if rng.random() < 0.8:   # a detection near it
                dt_b.append(b + rng.normal(0, 3, 4) * [1, 1, 0.5, 0.5]), dt_c.append(c if rng.random() < 0.9 else
                                                                                   (c + 1) % n_cls)
                dt_i.append(i), dt_s.append(rng.random())
        for _ in range(rng.integers(0, 3)):   # false positives
            dt_b.append(np.r_[rng.uniform(0, 80, 2), rng.uniform(4, 40, 2)]), dt_c.append(int(rng.integers(0, n_cls)))
            dt_i.append(i), dt_s.append(rng.random())
    arr = lambda a, shape=None: np.asarray(a, np.float64).reshape(shape) if shape else np.asarray(a)  # noqa: E731
    return (arr(gt_b, (-1, 4)), arr(gt_c), arr(gt_i), arr(dt_b, (-1, 4)), arr(dt_c), arr(dt_i), arr(dt_s),
            np.arange(1, n_img + 1), list(range(n_cls)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_identity_weights_equal_pycocotools(seed):
    case = _random_case(seed)
    gt, dt = build_coco_datasets(*case)
    ref = run_cocoeval(gt, dt, engine="pycocotools")
    got = weighted_ap(coco_matches(gt, dt))
    assert got["AP"] == pytest.approx(ref.stats[0], abs=1e-12)
    assert got["AP50"] == pytest.approx(ref.stats[1], abs=1e-12)
    assert got["AP75"] == pytest.approx(ref.stats[2], abs=1e-12)


def test_integer_weights_equal_duplicated_dataset():
    gb, gc, gi, db, dc, di, ds, imgs, cls = _random_case(5, n_img=12)
    w = np.random.default_rng(9).integers(0, 4, imgs.size)
    w[0] = 2
    # explicit duplication: image i copied w[i] times (new ids), copies adjacent
    new_id, G, D = 0, [[], [], []], [[], [], [], []]
    ids = []
    for n, i in enumerate(imgs):
        for _ in range(w[n]):
            new_id += 1
            ids.append(new_id)
            g = gi == i
            G[0].append(gb[g]), G[1].append(gc[g]), G[2].append(np.full(g.sum(), new_id))
            d = di == i
            D[0].append(db[d]), D[1].append(dc[d]), D[2].append(np.full(d.sum(), new_id)), D[3].append(ds[d])
    gt2, dt2 = build_coco_datasets(np.concatenate(G[0]), np.concatenate(G[1]), np.concatenate(G[2]),
                                   np.concatenate(D[0]), np.concatenate(D[1]), np.concatenate(D[2]),
                                   np.concatenate(D[3]), np.array(ids), cls)
    ref = run_cocoeval(gt2, dt2, engine="pycocotools").stats[0]
    gt, dt = build_coco_datasets(gb, gc, gi, db, dc, di, ds, imgs, cls)
    assert weighted_ap(coco_matches(gt, dt), w)["AP"] == pytest.approx(ref, abs=1e-12)


def test_sequence_bootstrap_is_paired_and_covers():
    case = _random_case(3, n_img=40)
    gt, dt = build_coco_datasets(*case)
    m = coco_matches(gt, dt)
    img_seq = np.repeat(np.arange(8), 5)            # 8 "sequences" of 5 frames
    draws = resample_draws(8, 200, seed=1)
    assert np.array_equal(draws, resample_draws(8, 200, seed=1))
    assert sequence_weights(img_seq, draws[0]).sum() == 40
    reps = replicate_aps(m, img_seq, draws)
    point = 100 * weighted_ap(m)["AP"]
    lo, hi = percentile_ci(reps)
    assert lo < point < hi and hi - lo > 0.5
    # a method compared with itself: every paired difference is exactly 0
    assert np.all(replicate_aps(m, img_seq, draws[:20]) - reps[:20] == 0)
    assert percentile_ci(np.array([np.nan])) is None
