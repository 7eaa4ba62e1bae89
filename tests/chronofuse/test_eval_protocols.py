"""Fixed-horizon and streaming pairing, oracles, filters, motion groups, recovery fraction."""

from __future__ import annotations

import numpy as np
import pytest

from chronofuse.eval import (
    RuntimeModel,
    evaluate_streaming,
    make_pairs,
    pair_fixed_horizon,
    pair_streaming,
    recovery_fraction,
    simulate_worker,
)
from chronofuse.io import BBOX_DTYPE
from chronofuse.timegrid import nearest_index

PERIOD = 16667  # 60 Hz labels
D = 33334       # two label periods


def moving_labels(n_t=40, n_obj=6, seed=0, speed=(150.0, 900.0), period=PERIOD, linear=True):
    """Boxes moving at constant velocity (px/s) on a label grid (numpy only)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_t, dtype=np.int64) * period
    rows = []
    for o in range(n_obj):
        x0, y0 = rng.uniform(100, 300, 2)
        ang = rng.uniform(0, 2 * np.pi)
        sp = rng.uniform(*speed)
        vx, vy = sp * np.cos(ang), sp * np.sin(ang)
        w, h = rng.uniform(15, 40, 2)
        for tt in t.tolist():
            rows.append((tt, x0 + vx * tt / 1e6, y0 + vy * tt / 1e6, w, h, o % 3, o + 1, 1.0))
    a = np.array(rows, dtype=BBOX_DTYPE)
    return a[np.argsort(a["t"], kind="stable")]


def oracle(labels, horizon):
    """Outputs at step t_k the ground truth at t_k + Δ, stamped t_k."""
    o = labels[labels["t"] >= horizon].copy()
    o["t"] -= horizon
    return o


def test_oracle_scores_100_and_stale_oracle_lower():
    lab = moving_labels()
    res = evaluate_streaming({"a": oracle(lab, D)}, {"a": lab}, horizon_us=D, skip_first_us=D)
    assert res["sAP"] == pytest.approx(100.0) and res["sAP50"] == pytest.approx(100.0)
    assert res["n_images_without_prediction"] == 0
    stale = evaluate_streaming({"a": lab}, {"a": lab}, horizon_us=D, skip_first_us=D)
    assert stale["sAP"] < 70.0
    zero = evaluate_streaming({"a": lab}, {"a": lab}, horizon_us=0)
    assert zero["sAP"] == pytest.approx(100.0)
    # the first two frames (τ < Δ) are targeted by no step: missed by default (images="all"), or not evaluated
    targeted = evaluate_streaming({"a": oracle(lab, D)}, {"a": lab}, horizon_us=D, images="targeted")
    assert targeted["sAP"] == pytest.approx(100.0) and targeted["n_images"] == 38
    assert targeted["n_gt_times_untargeted"] == 2
    miss = evaluate_streaming({"a": oracle(lab, D)}, {"a": lab}, horizon_us=D)
    assert miss["n_images_without_prediction"] == 2 and miss["sAP"] < 100.0 and miss["n_images"] == 40


def test_labels_on_another_grid_use_the_tolerance():
    lab = moving_labels(period=20000)            # 50 Hz labels
    pr = oracle(lab, 40000)
    pr = pr[pr["t"] >= 20000]
    pr["t"] -= 3000                               # steps 3 ms before the label grid
    exact = evaluate_streaming(pr, lab, horizon_us=43000, skip_first_us=60000, tolerance_us=0)
    assert exact["sAP"] == pytest.approx(100.0) and exact["n_images_without_prediction"] == 0
    res = evaluate_streaming(pr, lab, horizon_us=40000, skip_first_us=60000)   # 3 ms off: default tolerance 10 ms
    assert res["tolerance_us"] == 10000 and res["sAP"] == pytest.approx(100.0)
    off = evaluate_streaming(pr, lab, horizon_us=40000, skip_first_us=60000, tolerance_us=2000, images="all")
    assert off["n_images_without_prediction"] == off["n_images"] and off["sAP"] == 0.0


def test_nearest_index_ties_choose_earlier():
    steps = np.array([0, 10, 20])
    assert nearest_index(steps, np.array([5, 15, 16, 25, 26, -1]), 5).tolist() == [0, 1, 2, 2, -1, 0]


def test_step_grid_given_or_inferred():
    """Steps without rows: known from step_times, or from completing the regular grid of the rows."""
    lab = moving_labels(n_t=12)
    pr = oracle(lab, D)
    silent = np.unique(pr["t"])[[3, 4, 7]]                  # the detector output nothing at these steps
    pr = pr[~np.isin(pr["t"], silent)]
    grid = np.arange(10, dtype=np.int64) * PERIOD
    given = pair_fixed_horizon(pr, lab, D, step_times=grid, images="targeted")
    inferred = pair_fixed_horizon(pr, lab, D, images="targeted")
    rows_only = pair_fixed_horizon(pr, lab, D, step_times=np.unique(pr["t"]), images="targeted")
    assert given.img_time.size == inferred.img_time.size == 10 and rows_only.img_time.size == 7
    assert inferred.info["step_grid"] == {"regular grid completed from rows, extended over the labels' span": 1}
    assert np.array_equal(given.img_step, inferred.img_step)
    r = evaluate_streaming(pr, lab, D)   # default: all 12 frames, the 2 before Δ and the 3 silent steps missed
    assert r["n_images"] == 12 and r["n_images_without_prediction"] == 5
    assert r["AR100"] == pytest.approx(100.0 * 7 / 12)
    with pytest.raises(ValueError, match="not steps"):
        pair_fixed_horizon(pr, lab, D, step_times=grid[:2])
    with pytest.raises(ValueError, match="images"):
        pair_fixed_horizon(pr, lab, D, images="some")


def test_defaults_never_reward_missing_output():
    """A detector that is perfect at 3 of 12 steps and silent elsewhere (no rows, no step_times, no label_times).

    Under the former defaults (step grid = the rows' times, images = the targeted ones) only the 3 answered frames
    were scored and this scored sAP 100; every annotated frame counts now, so it scores at most 3/12 recall, and
    an output with no rows at all scores 0, not "undefined"."""
    lab = moving_labels(n_t=12)
    pr = oracle(lab, D)
    pr = pr[np.isin(pr["t"], np.unique(pr["t"])[4:7])]
    r = evaluate_streaming(pr, lab, D)
    assert r["n_images"] == 12 and r["n_images_without_prediction"] == 9
    assert r["AR100"] == pytest.approx(25.0) and r["sAP"] < 30.0
    empty = evaluate_streaming(np.zeros(0, BBOX_DTYPE), lab, D)
    assert empty["n_images"] == 12 and empty["sAP"] == 0.0
    # streaming protocol: the grid inferred from the rows reaches back to the labels' start and on to their end
    p = pair_streaming(pr, lab, runtimes=RuntimeModel("constant", 1000))
    assert p.info["n_steps"] == 12 and p.info["n_missed_images"] == 1    # τ = 0: no output exists yet


def test_ground_truth_grid_completed_from_label_rows():
    """Frames with no boxes between annotated ones are images without label_times (30 Hz rounded clock)."""
    lab = moving_labels(n_t=10, n_obj=1, period=1)
    lab["t"] = np.round(np.arange(10) * 1e6 / 30).astype(np.int64)      # 0, 33333, 66667, 100000, ...
    empty_frames = lab[[2, 5]]["t"]
    sparse = lab[~np.isin(lab["t"], empty_frames)]
    p = pair_fixed_horizon(sparse, sparse, 0)
    assert p.img_time.tolist() == lab["t"].tolist()
    assert p.info["gt_grid"] == {"regular grid completed from label rows": 1}
    fp = sparse.copy()
    extra = lab[[2]].copy()                                             # a detection on an empty frame
    r = evaluate_streaming(np.concatenate([fp, extra]), sparse, 0)
    assert r["n_images"] == 10 and r["sAP"] < 100.0
    irregular = sparse[[0, 1, 3]].copy()
    irregular["t"] = [0, 1000, 5000]
    assert pair_fixed_horizon(irregular, irregular, 0).info["gt_grid"] == {"label rows": 1}


def test_runtime_mismatch_names_step_times():
    lab = moving_labels(n_t=12)
    pr = oracle(lab, D)
    with pytest.raises(ValueError, match="step_times"):
        pair_streaming(pr, lab, runtimes={"sequence": np.full(3, 1000)})


def test_dense_steps_pick_the_nearest_step():
    """Steps 4x denser than labels: each label time gets the step whose t_k + Δ is nearest (ties: earlier)."""
    lab = moving_labels(n_t=10, period=20000)
    steps = np.arange(0, 200000, 5000, dtype=np.int64)
    pr = np.zeros(steps.size, dtype=BBOX_DTYPE)
    pr["t"], pr["w"], pr["h"], pr["class_confidence"] = steps, 5, 5, 1.0
    p = pair_fixed_horizon(pr, lab, 33000, step_times=steps, images="targeted")
    # τ = 40000 ← step 5000 (38000, |2000|) beats 10000 (43000); τ = 60000 ← 25000 (58000) beats 30000 (63000)
    assert p.img_time.tolist()[:2] == [40000, 60000] and p.img_step.tolist()[:2] == [5000, 25000]
    # τ=40000: 5000 → 37500 and 10000 → 42500 tie
    q = pair_fixed_horizon(pr, lab, 32500, step_times=steps, images="targeted")
    assert q.img_step.tolist()[0] == 5000


def test_filters():
    lab = moving_labels(n_t=10)
    small = lab.copy()
    small["w"] = small["h"] = 3.0
    both = np.sort(np.concatenate([lab, small], dtype=BBOX_DTYPE), order="t", kind="stable")
    p = make_pairs(both, both, 0)
    from chronofuse.eval import EvalConfig
    q = make_pairs(both, both, 0, config=EvalConfig(min_box_side=5.0, skip_first_us=2 * PERIOD))
    assert p.gt.size == both.size and q.gt.size == lab.size - 2 * 6
    assert q.img_time.min() == 2 * PERIOD and q.dt.size == q.gt.size
    r = evaluate_streaming(both, both, 0, min_box_diag=10.0)
    assert r["n_gt"] == lab.size


def _hand_timeline():
    steps = np.arange(6, dtype=np.int64) * 10000                  # 0..50 ms
    preds = np.zeros(6, dtype=BBOX_DTYPE)
    preds["t"], preds["x"], preds["y"], preds["w"], preds["h"] = steps, np.arange(6) * 100.0, 0, 20, 20
    preds["class_confidence"] = 1.0
    taus = np.arange(8, dtype=np.int64) * 10000                   # GT 0..70 ms
    lab = np.zeros(8, dtype=BBOX_DTYPE)
    lab["t"], lab["x"], lab["w"], lab["h"], lab["track_id"] = taus, np.minimum(np.arange(8), 5) * 100.0, 20, 20, 1
    return steps, preds, lab


def test_streaming_hand_built_timeline():
    """Worker with 15 ms runtime on steps every 10 ms (worked out by hand, mtli/sAP rules).

    step 0 runs [0, 15]; at 15 the latest step is 10 → [15, 30]; at 30 the latest is 30 (20 dropped) → [30, 45];
    40 → [45, 60]; 50 → [60, 75]. GT τ ↔ latest output available at or before τ:
    τ=0,10: none (missed); 20: step 0; 30: step 10 (available exactly at 30); 40: 10; 50: 30; 60: 40; 70: 40.
    """
    steps, preds, lab = _hand_timeline()
    proc, avail = simulate_worker(steps, np.full(6, 15000))
    assert proc.tolist() == [0, 1, 3, 4, 5] and avail.tolist() == [15000, 30000, 45000, 60000, 75000]
    p = pair_streaming(preds, lab, runtimes=RuntimeModel("constant", 15000), step_times=steps)
    assert p.img_step.tolist() == [-1, -1, 0, 10000, 10000, 30000, 40000, 40000]
    assert p.info["n_missed_images"] == 2 and p.info["in_time"] == 0.0
    assert p.info["mean_staleness_us"] == pytest.approx(np.mean([20, 20, 30, 20, 20, 30]) * 1000)
    assert p.info["n_skipped_steps"] == 1
    # a paired image's detections are exactly its step's rows
    assert np.array_equal(p.dt["t"], p.img_step[p.dt_img])
    # measured per-step runtimes: step k's own runtime is used
    p2 = pair_streaming(preds, lab, runtimes={"sequence": np.array([5000, 5000, 99999, 5000, 5000, 5000])})
    assert p2.img_step.tolist() == [-1, 0] + [10000] * 6 and p2.info["n_processed_steps"] == 4


def _mtli_reference(n_frames, period_us, runtimes_us):
    """Transcription of mtli/sAP rt_det.py (simulated clock) + streaming_eval.py association, frame indices."""
    t_total = n_frames * period_us
    t, last_fidx, timestamps, input_fidx, m = 0, None, [], [], 0
    while t < t_total:
        fidx = t // period_us
        if fidx == last_fidx:          # rt_det busy-waits for the next frame
            t = (fidx + 1) * period_us
            continue
        last_fidx = fidx
        t = t + runtimes_us[m]
        m += 1
        if t >= t_total:
            break
        timestamps.append(t)
        input_fidx.append(fidx)
    paired, tidx_p1 = [], 0
    for ii in range(n_frames):
        while tidx_p1 < len(timestamps) and timestamps[tidx_p1] <= ii * period_us:
            tidx_p1 += 1
        paired.append(-1 if tidx_p1 == 0 else input_fidx[tidx_p1 - 1])
    return paired


@pytest.mark.parametrize("seed", range(5))
def test_streaming_matches_mtli_reference(seed):
    n, period = 60, 10000
    steps, _, _ = _hand_timeline()
    steps = np.arange(n, dtype=np.int64) * period
    preds = np.zeros(n, dtype=BBOX_DTYPE)
    preds["t"], preds["w"], preds["h"], preds["class_confidence"] = steps, 10, 10, 1.0
    lab = preds.copy()
    model = RuntimeModel("uniform", 3000.0, 35000.0)
    from chronofuse.eval.streaming import sequence_rng
    draws = model.draw(sequence_rng(seed, "sequence"), n)
    expect = _mtli_reference(n, period, draws.tolist())
    p = pair_streaming(preds, lab, runtimes=model, seed=seed)
    got = [-1 if s < 0 else s // period for s in p.img_step.tolist()]
    assert got == expect
    paired = [(i, f) for i, f in enumerate(expect) if f >= 0]
    assert p.info["in_time"] == pytest.approx(np.mean([i == f for i, f in paired]))
    assert p.info["mean_staleness_us"] == pytest.approx(np.mean([(i - f) * period for i, f in paired]))
    # same seed → same result; another seed → (almost surely) another schedule
    assert pair_streaming(preds, lab, runtimes=model, seed=seed).img_step.tolist() == p.img_step.tolist()


def test_streaming_zero_runtime_equals_zero_delay():
    lab = moving_labels(n_t=20)
    a = evaluate_streaming(lab, lab, protocol="streaming", runtimes=RuntimeModel("constant", 0.0))
    assert a["in_time"] == 1.0 and a["sAP"] == pytest.approx(100.0) and a["mean_staleness_ms"] == 0.0


def test_runtime_specs():
    assert RuntimeModel.parse("const:30") == RuntimeModel("constant", 30000.0)
    assert RuntimeModel.parse("normal:30,5") == RuntimeModel("normal", 30000.0, 5000.0)
    for bad in ("normal:30", "const:x", "nofile.json", "uniform:5,1"):
        with pytest.raises(ValueError):
            RuntimeModel.parse(bad)


def test_motion_groups():
    lab = moving_labels(n_t=30, n_obj=9, speed=(10.0, 800.0), seed=3)
    res = evaluate_streaming(oracle(lab, D), lab, D, skip_first_us=D, motion_groups=3)
    g = res["motion_groups"]["groups"]
    sizes = [x["n_gt"] for x in g]
    assert max(sizes) - min(sizes) <= 1 and sum(sizes) == res["n_gt"]
    assert all(x["sAP"] == pytest.approx(100.0) for x in g)
    assert g[0]["displacement_max"] <= g[1]["displacement_min"] <= g[1]["displacement_max"] <= g[2]["displacement_min"]
    stale = evaluate_streaming(lab, lab, D, skip_first_us=D, motion_groups=3)["motion_groups"]["groups"]
    ref = evaluate_streaming(lab, lab, D, skip_first_us=D, motion_groups=3, engine="pycocotools")
    assert [x["sAP"] for x in ref["motion_groups"]["groups"]] == pytest.approx([x["sAP"] for x in stale], abs=1e-9)
    assert stale[0]["sAP"] > stale[2]["sAP"] + 20
    # streaming protocol: Δ = 33333 is 1 µs off the label grid; motion uses half the label spacing as tolerance
    st = evaluate_streaming(lab, lab, 33333, protocol="streaming", runtimes=RuntimeModel("constant", 10000.0),
                            motion_groups=3)["motion_groups"]
    assert sum(x["n_gt"] for x in st["groups"]) == lab.size - 2 * 9


def test_recovery_fraction():
    assert recovery_fraction(40.0, 30.0, 50.0) == pytest.approx(0.5)
    assert recovery_fraction(30.0, 30.0, 50.0) == 0.0 and recovery_fraction(50.0, 30.0, 50.0) == 1.0
    assert np.isnan(recovery_fraction(1.0, 2.0, 2.0))


def test_motion_groups_need_unique_track_ids():
    lab = moving_labels(n_t=10, n_obj=4)
    anon = lab.copy()
    anon["track_id"] = 0
    m = evaluate_streaming(oracle(anon, D), anon, D, motion_groups=3, images="targeted")["motion_groups"]
    assert m["n_without_history"] == 8 * 4 and sum(g["n_gt"] for g in m["groups"]) == 0
    m = evaluate_streaming(oracle(lab, D), lab, D, motion_groups=3, images="targeted")["motion_groups"]
    assert sum(g["n_gt"] for g in m["groups"]) == 8 * 4 and m["n_without_history"] == 0
