"""simbench/StreamingDetection-v0: Gymnasium conventions, availability-time reward, sAP, latency modes, datasets,
registration (module:id form and the entry point), vector envs."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from chronofuse.errors import InputError
from chronofuse.io import BBOX_DTYPE, make_events, save_labels, write_events
from chronofuse.viz import ON_BGR
from simbench.envs.agents import boxes_to_action
from simbench.envs.scoring import f1_at_iou
from simbench.envs.streaming_detection import StreamingDetectionEnv

TINY = dict(width=64, height=48)


def _boxes(rows, t=0):
    b = np.zeros(len(rows), BBOX_DTYPE)
    for i, (x, y, w, h, c, s) in enumerate(rows):
        b[i] = (t, x, y, w, h, c, i, s)
    return b


def test_f1_rule():
    gt = _boxes([(0, 0, 10, 10, 0, 1), (20, 20, 10, 10, 1, 1)])
    assert f1_at_iou(gt, gt)[0] == 1.0
    assert f1_at_iou(_boxes([]), _boxes([]))[0] == 1.0
    # shifted by 5 px of 10: IoU = 50/150 < 0.5 -> both missed, both false positives
    shifted = _boxes([(5, 0, 10, 10, 0, 1), (20, 20, 10, 10, 1, 1)])
    f1, tp, fp, fn = f1_at_iou(shifted, gt)
    assert (tp, fp, fn) == (1, 1, 1) and f1 == pytest.approx(0.5)
    # class must match
    assert f1_at_iou(_boxes([(0, 0, 10, 10, 2, 1)]), gt[:1])[1] == 0
    # a duplicate detection counts once: TP 1, FP 1
    assert f1_at_iou(_boxes([(0, 0, 10, 10, 0, 0.9), (0, 0, 10, 10, 0, 0.8)]), gt[:1])[1:] == (1, 1, 0)


@pytest.mark.slow
def test_check_env():
    env = StreamingDetectionEnv(scene="drones", duration_us=200_000, **TINY)
    check_env(env, skip_render_check=True)
    env.close()


def _episode(env, offset_us, seed, options=None):
    obs, info = env.reset(seed=seed, options=options)
    rewards, n_gt = [], 0
    while True:
        t = int(obs["t_us"][0])
        gt = env.ground_truth(t + offset_us)
        obs, r, term, trunc, info = env.step(boxes_to_action(gt, env.K))
        rewards.append(r)
        n_gt += info["n_gt"]
        if term or trunc:
            return np.array(rewards), info, n_gt


def test_availability_time_oracle_beats_stale_oracle_on_fast_target():
    env = StreamingDetectionEnv(scene="birds", speed=4.0, duration_us=500_000, **TINY)
    delta = env.horizon_us
    r_future, info_f, n_gt = _episode(env, delta, seed=3)
    assert n_gt > 0, "the scene must show the target"
    assert np.all(r_future == 1.0)                           # GT at t_k + Δ: the maximum, every step
    assert info_f["episode"]["sAP50"] == pytest.approx(100.0)
    r_stale, info_s, _ = _episode(env, 0, seed=3)            # GT at t_k: stale by Δ
    assert r_stale.mean() < r_future.mean() - 0.1
    assert info_s["episode"]["sAP"] < info_f["episode"]["sAP"]
    # the reward and the sAP come from the same pairing (t_k vs GT at t_k + Δ)
    assert info_s["episode"]["mean_reward"] == pytest.approx(r_stale.mean())
    env.close()


def test_render_rgb_array_and_render_fps():
    env = StreamingDetectionEnv(scene="drones", duration_us=300_000, render_mode="rgb_array", **TINY)
    obs, _ = env.reset(seed=1)
    env.step(boxes_to_action(env.ground_truth(int(obs["t_us"][0]) + env.horizon_us), env.K))
    img = env.render()
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8
    assert env.metadata["render_fps"] > 0
    env.close()


def test_lognormal_latency_is_seeded_and_varies():
    env = StreamingDetectionEnv(scene="drones", duration_us=300_000, latency="lognormal", **TINY)

    def lats(seed):
        obs, _ = env.reset(seed=seed)
        out = []
        while True:
            obs, _, term, _, info = env.step(boxes_to_action(np.zeros(0, BBOX_DTYPE), env.K))
            out.append(info["latency_us"])
            if term:
                return out
    a, b, c = lats(5), lats(5), lats(6)
    assert a == b and a != c and len(set(a)) > 1
    assert max(a) <= env.max_latency_us
    env.close()


def test_bad_action_is_rejected():
    env = StreamingDetectionEnv(scene="drones", duration_us=300_000, **TINY)
    env.reset(seed=0)
    act = boxes_to_action(np.zeros(0, BBOX_DTYPE), env.K)
    act["count"] = 1
    act["boxes"][0] = [np.nan, 0, 1, 1]
    with pytest.raises(InputError):
        env.step(act)
    with pytest.raises(InputError):
        env.step({"boxes": np.zeros((3, 4))})
    env.close()


def test_dataset_sequence(tmp_path):
    seq = tmp_path / "ds" / "speed_1x" / "test" / "seq_0000"
    seq.mkdir(parents=True)
    rng = np.random.default_rng(0)
    t = np.sort(rng.integers(0, 400_000, 4000))
    write_events(seq / "events.h5", make_events(t, rng.integers(0, 64, t.size), rng.integers(0, 48, t.size),
                                                rng.integers(0, 2, t.size)), 48, 64)
    lt = np.arange(0, 400_000, 20_000)
    labels = np.zeros(lt.size, BBOX_DTYPE)
    labels["t"], labels["x"], labels["y"], labels["w"], labels["h"] = lt, lt / 20_000, 10, 8, 8
    save_labels(seq / "labels.npy", labels)
    (seq / "meta.json").write_text(json.dumps({"duration_us": 400_000, "label_hz": 50.0}))
    env = StreamingDetectionEnv(**TINY)
    obs, info = env.reset(seed=0, options={"dataset": tmp_path / "ds", "sequence": "speed_1x/test/seq_0000"})
    t0 = int(obs["t_us"][0])
    ev = t[(t > t0 - env.window_us) & (t <= t0)]
    assert int(obs["events"].sum()) == ev.size                # every event of the window, nothing else
    rewards, info, _ = _episode(env, env.horizon_us, seed=0,
                                options={"dataset": tmp_path / "ds", "sequence": "speed_1x/test/seq_0000"})
    assert np.all(rewards == 1.0) and info["episode"]["sAP50"] == pytest.approx(100.0)
    with pytest.raises(InputError):
        StreamingDetectionEnv(width=32, height=32).reset(options={"dataset": seq})
    env.close()
    env = StreamingDetectionEnv(render_mode="rgb_array", **TINY)   # a dataset has no RGB: the event view
    env.reset(seed=0, options={"dataset": tmp_path / "ds", "sequence": "speed_1x/test/seq_0000"})
    img = env.render()
    assert img.shape == (48, 64, 3) and np.any(np.all(img == ON_BGR[::-1], axis=-1))
    env.close()


@pytest.mark.timeout(1200)
def test_make_in_fresh_process_without_importing_simbench():
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'simbench' not in sys.modules\n"
        "env = gym.make('simbench.envs:simbench/StreamingDetection-v0', scene='drones', width=32, height=24,"
        " duration_us=200000)\n"
        "obs, _ = env.reset(seed=0)\n"
        "assert obs['events'].shape == (20, 24, 32)\n"
        "assert gym.spec('simbench/Intercept-v0').entry_point == 'simbench.envs.intercept:InterceptEnv'\n"
        "assert gym.spec('simbench/StreamingDetectionWallClock-v0').nondeterministic\n"
        "print('ok')\n")
    # a hang guard, not a speed target: a fresh interpreter imports gymnasium, mujoco, numba and scipy, which takes
    # minutes on a loaded machine
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"


def test_sync_vector_env():
    envs = gym.make_vec("simbench.envs:simbench/StreamingDetection-v0", num_envs=2, vectorization_mode="sync",
                        scene="drones", duration_us=200_000, width=32, height=24)
    obs, _ = envs.reset(seed=0)
    assert obs["events"].shape == (2, 20, 24, 32)
    obs, r, term, trunc, _ = envs.step(envs.action_space.sample())
    assert r.shape == (2,) and np.all((r >= 0) & (r <= 1))
    envs.close()


def test_wallclock_latency_measures_the_agent():
    env = gym.make("simbench.envs:simbench/StreamingDetectionWallClock-v0", scene="drones", duration_us=300_000,
                   width=32, height=24)
    assert env.spec.nondeterministic
    env.reset(seed=0)
    import time
    time.sleep(0.02)
    _, _, _, _, info = env.step(boxes_to_action(np.zeros(0, BBOX_DTYPE), 16))
    assert 20_000 <= info["latency_us"] <= env.unwrapped.max_latency_us
    assert info["t_available_us"] == info["t_us"] + info["latency_us"]
    env.close()
