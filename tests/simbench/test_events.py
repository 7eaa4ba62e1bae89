"""Physics and contract tests of the DVS pixel model `simbench.events` (analytic cases, statistics, bad input)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from chronofuse.io import EVENT_DTYPE as IO_EVENT_DTYPE
from simbench.events import EVENT_DTYPE, DVSConfig, EventSimulator
from simbench.events.synthetic import TexturedPan

EPS = 1e-3


def lum(L: float) -> np.ndarray:
    """A 1×1 float32 frame whose log response log(I + eps) is L."""
    return np.array([[math.exp(L) - EPS]], dtype=np.float32)


def feed_all(sim: EventSimulator, frames, times) -> np.ndarray:
    evs = [sim.feed(f, t) for f, t in zip(frames, times)]
    return np.concatenate(evs) if evs else np.empty(0, EVENT_DTYPE)


# -- ESIM-exact timing -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("dL, c_on, c_off, dt", [
    (0.93, 0.2, 0.2, 1000),      # 4 ON crossings in one interval
    (-0.77, 0.2, 0.2, 1000),     # 3 OFF crossings
    (2.61, 0.15, 0.3, 3333),     # 17 ON crossings, asymmetric thresholds
    (-1.33, 0.15, 0.3, 20000),   # 4 OFF crossings with the OFF threshold
    (0.11, 0.2, 0.2, 1000),      # below threshold: nothing
])
def test_single_pixel_ramp_count_and_times(dL, c_on, c_off, dt):
    sim = EventSimulator(1, 1, DVSConfig.clean(pos_threshold=c_on, neg_threshold=c_off))
    L0, t0 = math.log(0.3 + EPS), 5000
    assert sim.feed(lum(L0), t0).size == 0
    ev = sim.feed(lum(L0 + dL), t0 + dt)
    C = c_on if dL > 0 else c_off
    n = math.floor(abs(dL) / C)
    assert ev.size == n
    assert np.all(ev["p"] == (1 if dL > 0 else 0))
    expected = t0 + np.arange(1, n + 1) * C / abs(dL) * dt
    assert np.all(np.abs(ev["t"] - expected) <= 1.0)
    assert np.unique(ev["t"]).size == n          # every crossing has its own time (no clumping)


def test_ramp_across_several_frames_keeps_reference():
    """A constant-slope ramp sampled at uneven times: crossing k at k·C/slope regardless of frame boundaries."""
    sim = EventSimulator(1, 1, DVSConfig.clean())
    slope = 1.37 / 7000.0                         # log units per µs
    L0 = math.log(0.05 + EPS)
    times = [0, 800, 2100, 2500, 5000, 7000]
    ev = feed_all(sim, [lum(L0 + slope * t) for t in times], times)
    n = math.floor(1.37 / 0.2)
    assert ev.size == n
    assert np.all(np.abs(ev["t"] - np.arange(1, n + 1) * 0.2 / slope) <= 1.0)


def test_uint8_equals_float_over_255():
    rng = np.random.default_rng(1)
    frames8 = [rng.integers(20, 256, (6, 7), dtype=np.uint8) for _ in range(5)]
    a = feed_all(EventSimulator(6, 7, DVSConfig.clean()), frames8, range(0, 5000, 1000))
    b = feed_all(EventSimulator(6, 7, DVSConfig.clean()), [(f / np.float32(255)).astype(np.float32)
                                                           for f in frames8], range(0, 5000, 1000))
    assert a.size > 0 and np.array_equal(a, b)


def test_linlog_response_is_linear_below_threshold():
    th, C = 0.1, 0.05
    sim = EventSimulator(1, 1, DVSConfig.clean(linlog_threshold=th, pos_threshold=C))
    sim.feed(np.array([[0.01]], np.float32), 0)
    ev = sim.feed(np.array([[0.05]], np.float32), 1000)
    dresp = 0.04 / (th + EPS)                     # tangent slope 1/(th + eps)
    n = math.floor(dresp / C)
    assert ev.size == n
    assert np.all(np.abs(ev["t"] - np.arange(1, n + 1) * C / dresp * 1000) <= 1.0)


# -- mismatch ----------------------------------------------------------------------------------------------------
def test_threshold_mismatch_statistics_and_clamp():
    sim = EventSimulator(200, 200, DVSConfig.clean(pos_threshold=0.2, neg_threshold=0.3, threshold_sigma=0.03),
                         seed=5)
    for arr, mean in ((sim.pos_thresholds, 0.2), (sim.neg_thresholds, 0.3)):
        assert abs(arr.mean() - mean) < 4 * 0.03 / 200
        assert abs(arr.std() - 0.03) < 0.03 * 0.02
    assert np.corrcoef(sim.pos_thresholds.ravel(), sim.neg_thresholds.ravel())[0, 1] < 0.02
    clamped = EventSimulator(100, 100, DVSConfig.clean(pos_threshold=0.05, threshold_sigma=0.2), seed=5)
    c = clamped.pos_thresholds
    assert c.min() == pytest.approx(0.01, abs=1e-7)
    frac = np.mean(c <= 0.01 + 1e-7)
    assert abs(frac - 0.4207) < 0.02             # P(N(0.05, 0.2²) < 0.01) = Φ(−0.2)


def test_events_use_each_pixels_threshold():
    sim = EventSimulator(30, 30, DVSConfig.clean(threshold_sigma=0.04), seed=2)
    I0 = np.full((30, 30), 0.2, np.float32)
    dL = 1.05
    I1 = (np.exp(np.log(I0.astype(np.float64) + EPS) + dL) - EPS).astype(np.float32)
    sim.feed(I0, 0)
    ev = sim.feed(I1, 1000)
    counts = np.zeros((30, 30), int)
    np.add.at(counts, (ev["y"], ev["x"]), 1)
    assert np.array_equal(counts, np.floor(dL / sim.pos_thresholds).astype(int))


# -- refractory --------------------------------------------------------------------------------------------------
def test_refractory_delays_and_rate_limits_without_losing_change():
    refr = 250.0
    sim = EventSimulator(1, 1, DVSConfig.clean(refractory_us=refr))
    L0 = math.log(0.1 + EPS)
    dL = 2.05                                      # crossings every 97.56 µs without refractory
    times = [0, 1000] + list(range(2000, 5000, 1000))
    ev = feed_all(sim, [lum(L0)] + [lum(L0 + dL)] * (len(times) - 1), times)
    assert ev.size == math.floor(dL / 0.2)         # delayed, not lost
    assert np.all(np.diff(ev["t"]) >= refr)
    first = 1000 * 0.2 / dL
    expected = first + refr * np.arange(ev.size)   # each one fires when the previous refractory period ends
    assert np.all(np.abs(ev["t"] - expected) <= 1.0)


def test_refractory_holds_on_random_input():
    refr = 700.0
    rng = np.random.default_rng(0)
    sim = EventSimulator(12, 12, DVSConfig.clean(refractory_us=refr, pos_threshold=0.1, neg_threshold=0.1))
    ev = feed_all(sim, [rng.random((12, 12), dtype=np.float32) for _ in range(60)], range(0, 60 * 500, 500))
    assert ev.size > 500
    pix = ev["y"].astype(int) * 12 + ev["x"]
    order = np.lexsort((ev["t"], pix))
    same = np.diff(pix[order]) == 0
    assert np.all(np.diff(ev["t"][order])[same] >= refr)


# -- photoreceptor low-pass --------------------------------------------------------------------------------------
@pytest.mark.parametrize("I0, I1, frame_us", [(0.1, 1.0, 10), (0.1, 1.0, 40), (1.0, 0.1, 10)])
def test_lowpass_step_reaches_63_percent_after_one_time_constant(I0, I1, frame_us):
    fc, C = 100.0, 0.01
    cfg = DVSConfig.clean(cutoff_hz=fc, pos_threshold=C, neg_threshold=C)
    a = cfg.cutoff_intensity_offset
    tau_us = 1e6 / (2 * math.pi * fc * (I1 + a) / (1 + a))    # cutoff scales with the new intensity
    sim = EventSimulator(1, 1, cfg)
    n_frames = int(3 * tau_us / frame_us)
    times = [0] + [frame_us * k for k in range(1, n_frames + 1)]
    ev = feed_all(sim, [np.array([[I0]], np.float32)] + [np.array([[I1]], np.float32)] * n_frames, times)
    dL = abs(math.log(I1 + EPS) - math.log(I0 + EPS))
    for frac_tau in (1.0, 2.0):
        n_at = np.count_nonzero(ev["t"] <= frac_tau * tau_us)
        expected = (1 - math.exp(-frac_tau)) * dL / C
        assert abs(n_at - expected) <= 1.5, (frac_tau, n_at, expected)
    assert np.all(ev["p"] == (1 if I1 > I0 else 0))


def test_lowpass_off_equals_clean_and_general_path_agrees():
    """A huge cutoff (α → 1) runs the general kernel; it must reproduce the clean kernel's events."""
    pan = TexturedPan(24, 32, 1, sigma_px=3.0, log_std=0.4, seed=3)
    frames = [pan.frame(k) for k in range(30)]
    times = range(0, 30_000, 1000)
    a = feed_all(EventSimulator(24, 32, DVSConfig.clean()), frames, times)
    b = feed_all(EventSimulator(24, 32, DVSConfig.clean(cutoff_hz=1e9)), frames, times)
    assert a.size > 1000
    assert abs(a.size - b.size) <= 0.002 * a.size
    if a.size == b.size:
        assert np.mean(a["t"] == b["t"]) > 0.99


# -- noise -------------------------------------------------------------------------------------------------------
def _static_run(cfg: DVSConfig, value: float, h: int, w: int, seconds: float, frame_us: int, seed: int = 0):
    sim = EventSimulator(h, w, cfg, seed=seed)
    frame = np.full((h, w), value, np.float32)
    n = int(seconds * 1e6 / frame_us)
    return sim, feed_all(sim, [frame] * (n + 1), [k * frame_us for k in range(n + 1)])


def test_static_scene_clean_gives_no_events():
    rng = np.random.default_rng(0)
    frame = rng.random((40, 50), dtype=np.float32)
    for f in (frame, (frame * 255).astype(np.uint8)):
        sim = EventSimulator(40, 50, DVSConfig.clean(threshold_sigma=0.05, refractory_us=100))
        assert feed_all(sim, [f] * 50, range(0, 50_000, 1000)).size == 0


def test_leak_rate_exact_without_spread():
    rate, T = 5.0, 10.0
    sim, ev = _static_run(DVSConfig.clean(leak_rate_hz=rate, leak_rate_sigma=0.0), 0.5, 10, 10, T, 10_000)
    assert np.all(ev["p"] == 1)                   # the reference sinks: leak events are ON
    counts = np.bincount(ev["y"].astype(int) * 10 + ev["x"], minlength=100)
    assert np.all(np.abs(counts - rate * T) <= 1)  # ±1 from the random leak phase


def test_leak_rate_lognormal_spread():
    rate, T = 2.0, 10.0
    sim, ev = _static_run(DVSConfig.clean(leak_rate_hz=rate, leak_rate_sigma=0.5), 0.3, 40, 40, T, 20_000)
    r = sim.leak_rates_hz.ravel()
    assert abs(np.log(r).std() - 0.5) < 0.03
    assert abs(r.mean() - rate) < 4 * rate * 0.53 / 40
    counts = np.bincount(ev["y"].astype(int) * 40 + ev["x"], minlength=1600)
    assert np.all(np.abs(counts - r * T) <= 1)
    assert abs(ev.size / (1600 * T) - r.mean()) < 0.05 * rate


@pytest.mark.parametrize("value, factor", [(0.0, 1.0), (1.0, 0.25), (0.5, 0.625)])
def test_shot_noise_rate_and_intensity_dependence(value, factor):
    rate, T, npix = 10.0, 10.0, 50 * 50
    sim, ev = _static_run(DVSConfig.clean(shot_noise_rate_hz=rate), value, 50, 50, T, 10_000)
    expected = rate * factor * T * npix           # darker pixels noisier (v2e: 4× darkest vs brightest)
    assert abs(ev.size - expected) < 4 * math.sqrt(expected)
    on = np.count_nonzero(ev["p"])
    assert abs(on - ev.size / 2) < 4 * math.sqrt(ev.size / 4)


# -- determinism -------------------------------------------------------------------------------------------------
def _pan_events(cfg: DVSConfig, seed: int, sim: EventSimulator | None = None) -> np.ndarray:
    pan = TexturedPan(20, 24, 1, sigma_px=2.0, log_std=0.4, seed=1)
    sim = sim or EventSimulator(20, 24, cfg, seed=seed)
    return feed_all(sim, [pan.frame(k) for k in range(25)], range(0, 25 * 1000, 1000))


def test_determinism_same_seed_identical_different_seed_differs():
    cfg = DVSConfig.noisy()
    a, b = _pan_events(cfg, 3), _pan_events(cfg, 3)
    assert a.size > 0 and np.array_equal(a, b)
    c = _pan_events(cfg, 4)
    assert not (a.size == c.size and np.array_equal(a, c))
    sim = EventSimulator(20, 24, cfg, seed=3)
    _pan_events(cfg, 3, sim)
    sim.reset()
    assert np.array_equal(_pan_events(cfg, 3, sim), a)   # reset replays a fresh simulator


# -- contract ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("preset", ["clean", "noisy", "realistic"])
def test_contract_first_feed_window_dtype_and_order(preset):
    W = 24
    pan = TexturedPan(20, W, 1, sigma_px=2.0, log_std=0.4, seed=2)
    sim = EventSimulator(20, W, DVSConfig.preset(preset), seed=0)
    assert EVENT_DTYPE == IO_EVENT_DTYPE
    first = sim.feed(pan.frame(0), 100)
    assert first.dtype == EVENT_DTYPE and first.size == 0
    t_prev, total = 100, 0
    for k, t in enumerate([1100, 1600, 4000, 4001, 9000], start=1):
        ev = sim.feed(pan.frame(k), t)
        assert ev.dtype == EVENT_DTYPE
        total += ev.size
        if ev.size:
            assert ev["t"].min() > t_prev and ev["t"].max() <= t
            key = ev["t"] * (20 * W) + ev["y"].astype(np.int64) * W + ev["x"]
            assert np.all(np.diff(key) >= 0)      # sorted by t, equal t by pixel index
            assert ev["p"].max() <= 1 and ev["x"].max() < W and ev["y"].max() < 20
        t_prev = t
    assert total > 0


def test_presets_and_overrides():
    c = DVSConfig.clean()
    assert (c.pos_threshold, c.neg_threshold) == (0.2, 0.2)
    assert c.threshold_sigma == c.refractory_us == c.cutoff_hz == c.leak_rate_hz == c.shot_noise_rate_hz == 0
    assert DVSConfig.clean(pos_threshold=0.3).pos_threshold == 0.3
    assert dataclasses.replace(DVSConfig.noisy(), cutoff_hz=0).cutoff_hz == 0
    r = DVSConfig.realistic()
    assert r.refractory_us > 0 and r.cutoff_hz > 0 and r.leak_rate_hz > 0 and r.shot_noise_rate_hz > 0
    with pytest.raises(ValueError, match="pos_threshold"):
        DVSConfig.clean(pos_threshold=0)
    with pytest.raises(ValueError, match="refractory_us"):
        DVSConfig(refractory_us=-1)
    with pytest.raises(ValueError, match="unknown DVS preset"):
        DVSConfig.preset("fancy")


def test_buffer_growth_on_huge_step():
    sim = EventSimulator(32, 32, DVSConfig.clean(pos_threshold=0.01))
    sim.feed(np.zeros((32, 32), np.float32), 0)
    ev = sim.feed(np.ones((32, 32), np.float32), 10_000)
    per_pixel = math.floor((math.log(1 + EPS) - math.log(EPS)) / 0.01)
    assert ev.size == per_pixel * 32 * 32
    assert np.all(np.diff(ev["t"]) >= 0)


# -- bad input ---------------------------------------------------------------------------------------------------
def test_bad_input_raises_value_error_naming_the_problem():
    sim = EventSimulator(4, 5, DVSConfig.clean())
    good = np.full((4, 5), 0.5, np.float32)
    with pytest.raises(ValueError, match="shape"):
        sim.feed(np.zeros((5, 4), np.float32), 0)
    with pytest.raises(ValueError, match="dtype"):
        sim.feed(np.zeros((4, 5), np.float64), 0)
    with pytest.raises(ValueError, match="dtype"):
        sim.feed(np.zeros((4, 5), np.int32), 0)
    with pytest.raises(ValueError, match="numpy array"):
        sim.feed([[0.5] * 5] * 4, 0)
    for value, word in ((np.nan, "NaN"), (np.inf, "inf"), (-0.1, "negative")):
        bad = good.copy()
        bad[2, 3] = value
        with pytest.raises(ValueError, match=word):
            sim.feed(bad, 0)                       # first feed
        sim.reset()
    sim.feed(good, 1000)
    for value, word in ((np.nan, "NaN"), (np.inf, "inf"), (-0.1, "negative")):
        bad = good.copy()
        bad[2, 3] = value
        with pytest.raises(ValueError, match=rf"{word}.*y=2, x=3"):
            sim.feed(bad, 2000)                    # later feed: state must stay untouched
    with pytest.raises(ValueError, match="strictly increasing"):
        sim.feed(good, 1000)
    with pytest.raises(ValueError, match="strictly increasing"):
        sim.feed(good, 500)
    with pytest.raises(ValueError, match="integer"):
        sim.feed(good, 1500.5)
    with pytest.raises(ValueError, match=">= 0"):
        EventSimulator(4, 5).feed(good, -1)
    with pytest.raises(ValueError, match="height"):
        EventSimulator(0, 5)
    with pytest.raises(ValueError, match="DVSConfig"):
        EventSimulator(4, 5, {"pos_threshold": 0.2})
    # after all the rejected calls the simulator behaves as if they never happened
    step = np.full((4, 5), 0.9, np.float32)
    ref = EventSimulator(4, 5, DVSConfig.clean())
    ref.feed(good, 1000)
    assert np.array_equal(sim.feed(step, 2000), ref.feed(step, 2000))


# -- low-pass with frame intervals that change every frame (adaptive frame steps) ----------------------------------
def _reference_lowpass_esim(frames, times, C, fc, a, substeps=64):
    """Independent float64 reference of the documented low-pass + ESIM model (thresholds C/C, nothing else).

    The filter is advanced over each interval in `substeps` fine sub-steps of the exact held-input step (the
    cutoff set by the new sample's min(I, 1)); between samples the filtered log signal is linear, and every
    crossing of ref ± k·C gets its own time, the first integer µs at or after it. Returns (t, pixel, p) sorted by
    (pixel, t)."""
    L_f = np.log(frames[0].astype(np.float64).ravel() + EPS)
    ref = L_f.copy()
    out = []
    for f, t0, t1 in zip(frames[1:], times[:-1], times[1:]):
        x = f.astype(np.float64).ravel()
        dt = t1 - t0
        rate = 2 * math.pi * fc * (np.minimum(x, 1.0) + a) / (1 + a) * 1e-6     # 1/µs
        L_in = np.log(x + EPS)
        L1 = L_f.copy()
        for _ in range(substeps):
            L1 += (1.0 - np.exp(-rate * dt / substeps)) * (L_in - L1)
        for i in np.flatnonzero(np.abs(L1 - ref) >= C):
            g = (L1[i] - L_f[i]) / dt
            sign = 1 if L1[i] > ref[i] else -1
            while sign * (L1[i] - ref[i]) >= C:
                ref[i] += sign * C
                u = (ref[i] - L_f[i]) / g
                out.append((t0 + min(max(math.ceil(u - 1e-6), 1), dt), i, 1 if sign > 0 else 0))
        L_f = L1
    ev = np.array(out, dtype=[("t", "i8"), ("i", "i8"), ("p", "u1")])
    return ev[np.lexsort((ev["t"], ev["i"]))]


@pytest.mark.parametrize("as_uint8", [False, True])
def test_lowpass_with_changing_frame_interval_matches_substepped_reference(as_uint8):
    """Random smooth input, low-pass on, a different frame interval every frame (0.2–9 ms, so the float path
    switches between the polynomial and the exp evaluation of α): same event count, times within 2 µs."""
    h, w, n_frames, C, fc = 4, 6, 120, 0.1, 200.0
    rng = np.random.default_rng(7)
    freq = rng.uniform(5.0, 40.0, (h, w))
    phase = rng.uniform(0.0, 2 * math.pi, (h, w))
    # float input: a few pixels above full scale (HDR, α uses min(I, 1)). Not for uint8: a pixel held at code 255
    # sits exactly on a threshold level (ref + k·C returns to the first frame's value), a float32-rounding tie.
    scale = np.where(rng.random((h, w)) < 0.2, 0.3 if as_uint8 else 1.5, 0.3)
    times = np.concatenate([[0], np.cumsum(rng.integers(200, 9000, n_frames))])
    frames = [(scale * np.exp(0.8 * np.sin(2 * math.pi * freq * t * 1e-6 + phase))).astype(np.float32)
              for t in times]
    if as_uint8:
        frames = [np.round(np.minimum(f, 1.0) * 255).astype(np.uint8) for f in frames]
        ref_frames = [f.astype(np.float32) / np.float32(255.0) for f in frames]
    else:
        ref_frames = frames
    cfg = DVSConfig.clean(cutoff_hz=fc, pos_threshold=C, neg_threshold=C)
    ev = feed_all(EventSimulator(h, w, cfg), frames, [int(t) for t in times])
    ref = _reference_lowpass_esim(ref_frames, [int(t) for t in times], C, fc, cfg.cutoff_intensity_offset)
    pix = ev["y"].astype(np.int64) * w + ev["x"]
    order = np.lexsort((ev["t"], pix))
    assert ref.size > 300
    assert ev.size == ref.size
    assert np.array_equal(pix[order], ref["i"]) and np.array_equal(ev["p"][order], ref["p"])
    assert np.abs(ev["t"][order] - ref["t"]).max() <= 2
