"""`simbench.envs.wrappers`: RL-library spaces (flat Box action, float32 1-D observations), Gymnasium's checker,
the action mapping, observation bounds of the raw envs, and the SB3 example where stable-baselines3 is installed."""

from __future__ import annotations

import runpy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from simbench.envs.wrappers import BoxDetectionAction, FlatObservation

from paths import REPO


def _detection_env(**kw):
    return gym.make("simbench.envs:simbench/StreamingDetection-v0", scene="drones", width=32, height=24,
                    duration_us=300_000, max_boxes=4, **kw)


def test_raw_spaces_are_bounded_and_not_an_8bit_image():
    env = _detection_env()
    obs, _ = env.reset(seed=0)
    ev, t = env.observation_space["events"], env.observation_space["t_us"]
    assert ev.dtype == np.uint8 and ev.high.max() == 10 and ev.low.min() == 0   # counts stop at 10, not 255
    assert t.high.max() <= 3.6e9 and env.observation_space.contains(obs)
    env.close()


def test_box_detection_action_maps_rows_to_detections():
    env = BoxDetectionAction(_detection_env())
    a = -np.ones((4, 6), np.float32)                        # every row below the score threshold
    a[2] = [0.0, 0.0, -0.5, -0.5, 0.8, 1.0]                 # u = (0.5, 0.5, 0.25, 0.25, 0.9, 1.0)
    a[0] = [-1.0, -1.0, -0.5, -0.5, 0.2, -1.0]              # score 0.6, class 0
    d = env.action(a.reshape(-1))
    assert d["count"] == 2 and d["scores"][:2] == pytest.approx([0.9, 0.6])
    assert d["boxes"][0] == pytest.approx([16.0, 12.0, 8.0, 6.0]) and d["classes"][:2].tolist() == [2, 0]
    assert env.unwrapped.action_space.contains(d)
    env.close()


@pytest.mark.parametrize("make", [
    lambda: FlatObservation(BoxDetectionAction(_detection_env())),
    lambda: FlatObservation(gym.make("simbench.envs:simbench/Intercept-v0", render_events=False, time_limit_s=0.3)),
])
def test_wrapped_envs_pass_the_checker_with_float32_vectors(make):
    env = make()
    check_env(env.unwrapped)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    for key, sp in env.observation_space.spaces.items():
        if isinstance(sp, gym.spaces.Box):
            assert sp.dtype == np.float32 and len(sp.shape) == 1 and obs[key].dtype == np.float32, key
    assert "t_s" in obs and "t_us" not in obs and 0.0 <= float(obs["t_s"][0]) < 1.0
    assert env.observation_space.contains(obs) and float(obs["events"].max()) <= 1.0
    env.close()


@pytest.mark.slow
def test_sb3_example_runs():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is the optional 'rl' extra")
    mod = runpy.run_path(str(REPO / "examples" / "sb3_smoke.py"))
    assert mod["main"](["--steps", "32"]) == 0
