"""Constant-velocity and Kalman extrapolation baselines: exactness on linear motion, causality, association."""

from __future__ import annotations

import numpy as np
import pytest

from chronofuse.baselines import ConstantVelocity, KalmanConfig, KalmanExtrapolator, associate, extrapolate, iou_matrix
from chronofuse.eval import evaluate_streaming, tune_kalman
from chronofuse.io import BBOX_DTYPE

PERIOD, D = 20000, 40000


def linear(n_t=30, n_obj=6, seed=0, speed=(50.0, 400.0), growth=True):
    rng = np.random.default_rng(seed)
    rows = []
    for o in range(n_obj):
        x0, y0 = rng.uniform(150, 350, 2)
        vx, vy = rng.uniform(*speed, 2) * rng.choice([-1, 1], 2)
        w0, h0 = rng.uniform(30, 60, 2)
        vw = rng.uniform(-60, 60) if growth else 0.0
        for tt in (np.arange(n_t) * PERIOD).tolist():
            s = tt / 1e6
            w, h = w0 + vw * s, h0 + 0.5 * vw * s
            cx, cy = x0 + vx * s, y0 + vy * s
            rows.append((tt, cx - w / 2, cy - h / 2, w, h, o % 3, o + 1, rng.uniform(0.3, 1.0)))
    a = np.array(rows, dtype=BBOX_DTYPE)
    return a[np.argsort(a["t"], kind="stable")]


def test_iou_and_association():
    a = np.array([[0, 0, 10, 10], [20, 0, 10, 10]], float)
    b = np.array([[21, 0, 10, 10], [1, 0, 10, 10], [100, 100, 5, 5]], float)
    iou = iou_matrix(a, b)
    assert iou[0, 1] == pytest.approx(90 / 110) and iou[0, 2] == 0
    ia, ib = associate(a, np.array([0, 0]), b, np.array([0, 0, 0]), 0.1)
    assert ia.tolist() == [1, 0] and ib.tolist() == [0, 1]
    ia, ib = associate(a, np.array([0, 1]), b, np.array([0, 1, 0]), 0.1)   # class consistency
    assert ia.size == 0


@pytest.mark.parametrize("method", ["cv", "kalman"])
def test_linear_motion_is_recovered(method):
    lab = linear()
    ext = extrapolate({"a": lab}, D, method=method)
    assert ext["a"].dtype == BBOX_DTYPE and np.array_equal(ext["a"]["t"], lab["t"])
    skip = PERIOD + D if method == "cv" else 4 * PERIOD + D   # CV needs two steps; KF a few to converge
    res = evaluate_streaming(ext, {"a": lab}, D, skip_first_us=skip)
    stale = evaluate_streaming({"a": lab}, {"a": lab}, D, skip_first_us=skip)
    if method == "cv":
        assert res["sAP"] == pytest.approx(100.0)
        later = ext["a"][ext["a"]["t"] >= PERIOD]
        target = lab[lab["t"] >= PERIOD + D]
        n = target.size
        np.testing.assert_allclose(later["x"][:n], target["x"], atol=1e-3)
    else:
        assert res["sAP"] > 95.0
    assert stale["sAP"] < res["sAP"] - 20


@pytest.mark.parametrize("method", ["cv", "kalman"])
def test_causal(method):
    """Future detections never change past outputs: run on prefixes and compare."""
    rng = np.random.default_rng(1)
    lab = linear(n_t=20, seed=2)
    noisy = lab.copy()
    noisy["x"] += rng.normal(0, 1.0, lab.size).astype(np.float32)
    noisy = noisy[rng.random(lab.size) > 0.15]                     # missed detections
    full = extrapolate(noisy, D, method=method)
    for cut in (3 * PERIOD, 9 * PERIOD, 15 * PERIOD):
        part = extrapolate(noisy[noisy["t"] <= cut], D, method=method)
        np.testing.assert_array_equal(part, full[full["t"] <= cut])


def test_kalman_track_management():
    kf = KalmanExtrapolator(KalmanConfig(max_age=1))
    b = np.zeros(1, dtype=BBOX_DTYPE)
    b["x"], b["y"], b["w"], b["h"], b["class_confidence"] = 10, 10, 20, 20, 1.0
    kf.step(0, b, D)
    kf.step(PERIOD, b, D)
    assert kf.ids.tolist() == [1]
    other = b.copy()
    other["class_id"] = 1                                          # same place, other class: new track
    out = kf.step(2 * PERIOD, other, D)
    assert sorted(kf.ids.tolist()) == [1, 2] and out["track_id"][0] == 2
    empty = np.zeros(0, dtype=BBOX_DTYPE)
    kf.step(3 * PERIOD, empty, D)
    kf.step(4 * PERIOD, empty, D)                                  # unmatched for 2 > max_age steps: death
    assert kf.ids.size == 0
    with pytest.raises(ValueError):
        kf.step(4 * PERIOD, empty, D)
    cv = ConstantVelocity()
    cv.step(0, b, D)
    moved = b.copy()
    moved["x"] += 4.0
    out = cv.step(PERIOD, moved, D)
    assert out["x"][0] == pytest.approx(14.0 + 4.0 * D / PERIOD)


def test_tune_kalman_returns_best_of_grid():
    lab = linear(n_t=15, seed=4)
    best, table = tune_kalman({"a": lab}, {"a": lab}, D, grid={"meas_std": (0.02, 0.5)}, skip_first_us=3 * PERIOD)
    assert len(table) == 2
    assert best.meas_std == max(table, key=lambda r: r["sAP"])["config"]["meas_std"]


def test_bad_method():
    with pytest.raises(ValueError, match="baseline"):
        extrapolate(linear(n_t=2), D, method="magic")


def test_baselines_do_not_import_eval():
    """Layering: evaluation uses the baselines (tuning), the baselines never import evaluation."""
    import subprocess
    import sys
    code = ("import sys, chronofuse.baselines, chronofuse.baselines.kalman; "
            "print(sorted(m for m in sys.modules if m.startswith('chronofuse.eval')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]"
