"""Bootstrap confidence intervals of COCO AP over sequences (images grouped by the sequence they come from).

Frames of one sequence are strongly correlated, so the unit of resampling is the sequence: a bootstrap replicate
draws S sequences with replacement out of the S evaluated ones, and every image of a sequence drawn m times counts
m times. Re-running COCOeval per replicate is wasteful, because COCO's per-image matching (`evaluateImg`) does not
depend on the other images: only the accumulation (sort all detections of a class by score, cumulative TP / FP,
interpolated precision at 101 recall points) does. So we run pycocotools' `evaluate()` once (area "all",
maxDets 100) and re-accumulate with image weights; with all weights 1 this *is* COCO's `accumulate()` (tested to
1e-12 against pycocotools' AP), and integer weights equal COCOeval on a dataset with those images duplicated.

`resample_draws` gives sequence resamples that serve several methods alike (paired), so that differences between
methods (e.g. ChronoFuse − RVT) get a CI that accounts for their correlation; `replicate_aps` scores one method on
them and `percentile_ci` gives the percentile interval of the replicates (2.5 %, 97.5 % by default).
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass

import numpy as np

from chronofuse.eval.coco import make_cocoeval

#: COCO's recall points 0:.01:1
REC_THRS = np.linspace(0.0, 1.0, 101)


@dataclass
class ClassMatches:
    """Per-image COCO matches of one category, detections in COCO's accumulation order.

    score (D,), img (D,) image index (0-based) of each detection, tp / fp (T, D) bool (ignored detections are
    neither), gt_per_img (I,) non-ignored ground-truth boxes per image."""

    score: np.ndarray
    img: np.ndarray
    tp: np.ndarray
    fp: np.ndarray
    gt_per_img: np.ndarray


@dataclass
class Matches:
    """COCO matches of one evaluation: a `ClassMatches` per category, for I images."""

    classes: list[ClassMatches]
    n_images: int


def coco_matches(gt: dict, dt: dict, max_det: int = 100) -> Matches:
    """Per-image matches of COCO datasets (`chronofuse.eval.coco.build_coco_datasets`) through pycocotools'
    `COCOeval.evaluate()` (bbox, area "all", `max_det` per image and class). Images are indexed in the order of
    ``gt["images"]``."""
    img_ids = [im["id"] for im in gt["images"]]
    cat_ids = [c["id"] for c in gt["categories"]]
    index = {i: n for n, i in enumerate(img_ids)}
    ev = make_cocoeval(gt, dt, "pycocotools")
    ev.params.areaRng, ev.params.areaRngLbl, ev.params.maxDets = [[0.0, 1e10]], ["all"], [int(max_det)]
    with contextlib.redirect_stdout(io.StringIO()):
        ev.evaluate()
    n_img, n_t = len(img_ids), len(ev.params.iouThrs)
    classes = []
    for k in range(len(cat_ids)):
        per = ev.evalImgs[k * n_img:(k + 1) * n_img]   # evaluate() orders evalImgs by (category, area, image)
        scores, imgs, tps, fps = [], [], [], []
        gt_n = np.zeros(n_img, np.int64)
        for e in per:
            if e is None:
                continue
            i = index[e["image_id"]]
            gt_n[i] = int(np.count_nonzero(np.asarray(e["gtIgnore"]) == 0))
            d = len(e["dtScores"][:max_det])
            if d == 0:
                continue
            dtm = np.asarray(e["dtMatches"])[:, :d]
            dig = np.asarray(e["dtIgnore"])[:, :d].astype(bool)
            scores.append(np.asarray(e["dtScores"][:max_det], np.float64))
            imgs.append(np.full(d, i, np.int64))
            tps.append((dtm > 0) & ~dig)
            fps.append((dtm == 0) & ~dig)
        if scores:
            s = np.concatenate(scores)
            order = np.argsort(-s, kind="mergesort")   # COCO's accumulate order
            cm = ClassMatches(s[order], np.concatenate(imgs)[order], np.concatenate(tps, 1)[:, order],
                              np.concatenate(fps, 1)[:, order], gt_n)
        else:
            cm = ClassMatches(np.zeros(0), np.zeros(0, np.int64), np.zeros((n_t, 0), bool), np.zeros((n_t, 0), bool),
                              gt_n)
        classes.append(cm)
    return Matches(classes, n_img)


def _precision(cm: ClassMatches, w: np.ndarray) -> np.ndarray | None:
    """(T, R) interpolated precision of one class with image weights `w`, None if it has no ground truth."""
    npig = float(np.dot(cm.gt_per_img, w))
    if npig == 0:
        return None
    q = np.zeros((cm.tp.shape[0], REC_THRS.size))
    if cm.score.size == 0:
        return q
    wd = w[cm.img]
    tp = np.cumsum(cm.tp * wd, axis=1, dtype=np.float64)
    fp = np.cumsum(cm.fp * wd, axis=1, dtype=np.float64)
    rc = tp / npig
    pr = tp / (fp + tp + np.spacing(1))
    pr = np.maximum.accumulate(pr[:, ::-1], axis=1)[:, ::-1]   # COCO's precision envelope
    for t in range(tp.shape[0]):
        idx = np.searchsorted(rc[t], REC_THRS, side="left")
        ok = idx < rc.shape[1]
        q[t, ok] = pr[t, idx[ok]]
    return q


def weighted_ap(m: Matches, weights: np.ndarray | None = None) -> dict[str, float]:
    """AP (mean over IoU .50:.95, recall points and classes with ground truth), AP50 and AP75 — fractions, nan if no
    class has ground truth — with per-image weights (None = 1 each: COCO's numbers)."""
    w = np.ones(m.n_images) if weights is None else np.asarray(weights, np.float64)
    ps = [p for p in (_precision(c, w) for c in m.classes) if p is not None]
    if not ps:
        return {"AP": float("nan"), "AP50": float("nan"), "AP75": float("nan")}
    p = np.stack(ps)   # (K, T, R)
    return {"AP": float(p.mean()), "AP50": float(p[:, 0].mean()), "AP75": float(p[:, 5].mean())}


def sequence_weights(img_seq: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """Image weights of one replicate: how often each image's sequence was drawn (`draws`: sequence indices)."""
    counts = np.bincount(np.asarray(draws, np.int64), minlength=int(img_seq.max(initial=-1)) + 1)
    return counts[np.asarray(img_seq, np.int64)].astype(np.float64)


def resample_draws(n_sequences: int, n_boot: int, seed: int = 0) -> np.ndarray:
    """(n_boot, S) sequence indices drawn with replacement (the same draws serve every method: paired)."""
    rng = np.random.default_rng(seed)
    return rng.integers(0, n_sequences, size=(int(n_boot), int(n_sequences)))


def replicate_aps(m: Matches, img_seq: np.ndarray, draws: np.ndarray, metric: str = "AP") -> np.ndarray:
    """`metric` (percent) of every replicate in `draws` ((B, S) sequence indices; `img_seq` maps images to 0..S−1)."""
    return np.array([100.0 * weighted_ap(m, sequence_weights(img_seq, d))[metric] for d in draws])


def percentile_ci(values: np.ndarray, level: float = 0.95) -> tuple[float, float] | None:
    """The (lo, hi) percentile interval of bootstrap replicates (nan replicates dropped), None if none."""
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    a = (1.0 - level) / 2.0
    return float(np.quantile(v, a)), float(np.quantile(v, 1.0 - a))
