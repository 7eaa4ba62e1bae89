"""Benchmark: chronofuse.eval end to end (pairing + filtering + COCO) vs pycocotools COCOeval on the same pairs.

Workload: `--frames` ground-truth frames (default 10,000, in 20 sequences at 60 Hz) × `--boxes` objects (default
10) moving linearly; predictions at every step t_k = the ground truth at t_k + Δ with box noise, 10% misses,
score ties, plus one false positive per frame. Times:

* ours: `evaluate_streaming(predictions, labels, horizon_us=Δ)` from the raw BBOX_DTYPE arrays (faster-coco-eval);
* pycocotools: COCO index + COCOeval evaluate / accumulate / summarize on the COCO dicts of the same pairs
  (their construction is *not* timed, which favours pycocotools).

Prints both times, the speed-up and the max |difference| of the 12 COCO stats. Goal: ≥ 5× with identical numbers.
Timings on a shared machine are noisy: compare the ratio of runs done side by side.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import time

import numpy as np

from chronofuse.eval import evaluate_streaming, make_pairs
from chronofuse.eval.api import class_ids_of, coco_datasets_of
from chronofuse.io import BBOX_DTYPE

PERIOD, D = 16667, 33334


def workload(frames: int, boxes: int, n_seq: int = 20, seed: int = 0):
    rng = np.random.default_rng(seed)
    per = frames // n_seq
    labels, preds = {}, {}
    for s in range(n_seq):
        t = np.arange(per, dtype=np.int64) * PERIOD
        x0, y0 = rng.uniform(50, 1100, boxes), rng.uniform(50, 600, boxes)
        vx, vy = rng.uniform(-300, 300, boxes), rng.uniform(-300, 300, boxes)
        w, h = rng.uniform(8, 150, boxes), rng.uniform(8, 150, boxes)
        tt = np.repeat(t, boxes)
        o = np.tile(np.arange(boxes), per)
        lab = np.zeros(tt.size, dtype=BBOX_DTYPE)
        lab["t"], lab["x"], lab["y"] = tt, x0[o] + vx[o] * tt / 1e6, y0[o] + vy[o] * tt / 1e6
        lab["w"], lab["h"], lab["class_id"], lab["track_id"], lab["class_confidence"] = w[o], h[o], o % 3, o + 1, 1
        pr = lab[lab["t"] >= D].copy()
        pr["t"] -= D
        pr["x"] += rng.normal(0, 2, pr.size)
        pr["y"] += rng.normal(0, 2, pr.size)
        pr["class_confidence"] = np.round(rng.random(pr.size), 2)
        pr = pr[rng.random(pr.size) > 0.1]
        fp = np.zeros(per, dtype=BBOX_DTYPE)
        fp["t"], fp["x"], fp["y"], fp["w"], fp["h"] = t, rng.uniform(0, 1200, per), rng.uniform(0, 700, per), 30, 30
        fp["class_id"], fp["class_confidence"] = rng.integers(0, 3, per), rng.random(per)
        pr = np.concatenate([pr, fp], dtype=BBOX_DTYPE)
        labels[f"seq{s:03d}"] = lab
        preds[f"seq{s:03d}"] = pr[np.argsort(pr["t"], kind="stable")]
    return preds, labels


def run_pycocotools(gt: dict, dt: dict) -> np.ndarray:
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval
    with contextlib.redirect_stdout(io.StringIO()):
        cg, cd = COCO(), COCO()
        cg.dataset, cd.dataset = gt, dt
        cg.createIndex()
        cd.createIndex()
        ev = COCOeval(cg, cd, "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return np.asarray(ev.stats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10_000)
    ap.add_argument("--boxes", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=1, help="repeat each timing, report the best")
    a = ap.parse_args()
    preds, labels = workload(a.frames, a.boxes)
    n_gt = sum(v.size for v in labels.values())
    n_dt = sum(v.size for v in preds.values())
    print(f"workload: {a.frames} frames, {n_gt} ground-truth boxes, {n_dt} predictions, Δ = {D} µs")
    ours_t, ref_t = [], []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        res = evaluate_streaming(preds, labels, horizon_us=D)
        ours_t.append(time.perf_counter() - t0)
        pairs = make_pairs(preds, labels, D)
        gt, dt = coco_datasets_of(pairs, class_ids_of(pairs, None))
        t0 = time.perf_counter()
        ref = run_pycocotools(gt, dt)
        ref_t.append(time.perf_counter() - t0)
    ours = np.asarray(res["coco_stats"])
    print(f"ours (pairing + filtering + faster-coco-eval): {min(ours_t):.2f} s   sAP = {res['sAP']:.4f}")
    print(f"pycocotools COCOeval on the same pairs:        {min(ref_t):.2f} s   AP  = {100 * ref[0]:.4f}")
    print(f"speed-up: {min(ref_t) / min(ours_t):.1f}x   max |stats difference|: {np.abs(ours - ref).max():.3g}")
    print("(shared machine: timings are noisy; the ratio of side-by-side runs is what counts)")


if __name__ == "__main__":
    main()
