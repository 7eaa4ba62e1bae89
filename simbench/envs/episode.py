"""One episode of the interception benchmark (`simbench.envs.bench`): the agents, their detectors and pursuers,
and `run_one`, which flies one proportional-navigation pursuer (`simbench.envs.agents.PNAgent`, N = 3) on
`Intercept-v0` and returns its record.

    s = BenchSettings(horizon_us=33333, width=384, height=288, duration_s=8.0)
    rec = run_one("rvt", "rvt.pt", speed=4.0, seed=0, s=s)   # {"capture": ..., "time_to_intercept_s": ..., ...}

This module and what it imports decide an episode's outcome; the benchmark's episode cache is keyed by that code
(`simbench.envs.bench.code_id`), not by the statistics and tables around it (`simbench.envs.bench_report`).
Units: times in s, distances in m, Δ in µs, box sides in px.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.errors import InputError
from chronofuse.units import DEFAULT_PERIOD_US

AGENTS = ("gt", "gt-delayed", "gt-delayed-ego", "gt-delayed-kalman", "gt-delayed-ego-kalman", "rvt", "rvt-ego",
          "rvt-kalman", "rvt-ego-kalman", "chronofuse", "chronofuse-ego", "chronofuse-mix", "chronofuse-mix-ego",
          "chronofuse-stab")
#: learned agent -> checkpoint kind (``--<kind>-ckpt``, ``<ckpt-dir>/<kind>.pt``)
LEARNED = {"rvt": "rvt", "rvt-ego": "rvt", "rvt-kalman": "rvt", "rvt-ego-kalman": "rvt", "chronofuse": "chronofuse",
           "chronofuse-ego": "chronofuse", "chronofuse-mix": "chronofuse-mix", "chronofuse-mix-ego": "chronofuse-mix",
           "chronofuse-stab": "chronofuse-stab"}
#: agents whose pursuer predicts in the world frame (`simbench.envs.ego.EgoKalman`)
EGO = ("gt-delayed-ego-kalman", "rvt-ego-kalman")
#: agents whose boxes are re-projected into the camera at availability time (`EgoReprojectDetector`) -> the
#: camera pose the wrapped detector's boxes are taken in ("cutoff": t_k; "extrapolated": t_k + Δ continued at the
#: camera's last rates, what ChronoFuse trained on ordinary rollout labels can infer)
REPROJECT = {"gt-delayed-ego": "cutoff", "rvt-ego": "cutoff", "chronofuse-ego": "extrapolated",
             "chronofuse-mix-ego": "extrapolated"}
#: agents whose ChronoFuse trained on ego-stabilised future targets (`chronofuse.data.DataConfig.future_labels`,
#: `simbench.envs.ego_labels`): its boxes of t_k + Δ are in the camera of t_k, re-projected from there ("cutoff")
STABILISED = ("chronofuse-stab",)

@dataclass(frozen=True)
class BenchSettings:
    """Env and agent settings shared by every episode: Δ (µs), camera resolution (px), time limit (s), scene,
    seed of episode 0, torch device of learned agents, and `hfov_deg` (deg) replacing the scene's lens (None: the
    scene's; for lens sweeps)."""

    horizon_us: int = DEFAULT_PERIOD_US
    width: int = 384
    height: int = 288
    duration_s: float = 8.0
    scene: str = "intercept"
    seed: int = 0
    device: str = "cpu"
    hfov_deg: float | None = None


def make_detector(agent: str, horizon_us: int, ckpt: Path | None, device: str,
                  resolution: tuple[int, int] | None = None):
    """The detector of `agent` (one of `AGENTS`) with latency Δ = `horizon_us`; learned agents load `ckpt` and check
    it against the camera `resolution` (W, H); the ``REPROJECT`` agents wrap their base agent's detector in an
    `EgoReprojectDetector` (its default rate window: the env's events window, one 33.333 ms step); the
    ``STABILISED`` agents wrap a ChronoFuse checkpoint trained on a future-labels file (else InputError) in one
    from the camera of t_k."""
    from simbench.envs.agents import EgoReprojectDetector, GroundTruthDetector, KalmanDetector, ModelDetector

    if agent not in AGENTS:
        raise InputError(f"unknown agent {agent!r} (known: {', '.join(AGENTS)})")
    if agent in REPROJECT:
        inner = make_detector(agent.removesuffix("-ego"), horizon_us, ckpt, device, resolution)
        return EgoReprojectDetector(inner, REPROJECT[agent])
    if agent in STABILISED:
        det = ModelDetector(ckpt, latency_us=horizon_us, horizon_us=horizon_us, device=device, resolution=resolution)
        if getattr(det.train_cfg.data, "future_labels", None) is None:
            raise InputError(f"{ckpt}: {agent} needs a ChronoFuse trained on ego-stabilised future targets "
                             "(data config future_labels); this one trained on the labels (use the chronofuse agent)")
        return EgoReprojectDetector(det, "cutoff")
    if agent == "gt":
        return GroundTruthDetector(0, 0)
    if agent in ("gt-delayed", "gt-delayed-ego-kalman"):
        return GroundTruthDetector(horizon_us, 0)
    if agent == "gt-delayed-kalman":
        return KalmanDetector(GroundTruthDetector(horizon_us, 0), horizon_us)
    horizon = horizon_us if agent.startswith("chronofuse") else 0
    det = ModelDetector(ckpt, latency_us=horizon_us, horizon_us=horizon, device=device, resolution=resolution)
    return KalmanDetector(det, horizon_us) if agent == "rvt-kalman" else det


def make_pursuer(agent: str):
    """The PN pursuer of `agent`: with an `EgoKalman` predictor for the ``*-ego-kalman`` agents."""
    from simbench.envs.agents import EgoKalman, PNAgent

    return PNAgent(predictor=EgoKalman() if agent in EGO else None)


# ------------------------------------------------------------------------------------------------------- episodes
_ENVS: dict = {}


def _env(agent: str, ckpt: str | None, speed: float, s: BenchSettings, render_events: bool):
    import dataclasses

    from simbench.envs.intercept import InterceptEnv
    from simbench.scenes import load_scene

    key = (agent, ckpt, float(speed), s, render_events)
    if key not in _ENVS:
        for old in list(_ENVS):      # one env per process at a time (GL contexts, detector state)
            _ENVS.pop(old).close()
        from simbench.envs.agents import GatedDetector

        # every agent's detector behind the same track gate (it also decides where the camera points)
        det = GatedDetector(make_detector(agent, s.horizon_us, None if ckpt is None else Path(ckpt), s.device,
                                          (s.width, s.height)))
        scene = load_scene(s.scene)
        if s.hfov_deg is not None:
            scene = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, hfov_deg=float(s.hfov_deg)))
        _ENVS[key] = InterceptEnv(scene=scene, speed=speed, width=s.width, height=s.height, detector=det,
                                  render_events=render_events, time_limit_s=s.duration_s)
    return _ENVS[key]


def run_one(agent: str, ckpt: str | None, speed: float, seed: int, s: BenchSettings,
            record: bool = False) -> dict[str, Any]:
    """One episode: the per-episode record (capture, crash, time to intercept, miss distance, steps, the ground
    truth's median longer box side px over the steps and the fraction of steps with the target in view). With
    `record`, also ``trace``: per step the events histogram, the available boxes, the ground truth at t and both
    positions (for `write_video`; events are rendered for oracle agents too)."""
    env = _env(agent, ckpt, speed, s, render_events=record or agent in LEARNED)
    pn = make_pursuer(agent)
    obs, info = env.reset(seed=int(seed))
    pn.reset(info)
    sides, steps, trace = [], 0, []
    while True:
        obs, _, term, trunc, info = env.step(pn.act(obs))
        steps += 1
        gt = env.ground_truth(int(obs["t_us"][0]))
        sides.append(float(max(gt["w"][0], gt["h"][0])) if gt.size else 0.0)
        if record:
            n = int(obs["det_count"])
            trace.append({"t_us": int(obs["t_us"][0]), "events": obs["events"].copy(),
                          "det": obs["det_boxes"][:n].copy(), "gt": gt.copy(),
                          "interceptor_m": np.asarray(obs["position"], np.float64).copy(),
                          "target_m": env._target_pos(int(obs["t_us"][0])).copy()})
        if term or trunc:
            break
    s_arr = np.array(sides)
    out = {"seed": int(seed), "capture": bool(info["capture"]), "crash": bool(info["crash"]),
           "time_to_intercept_s": float(info["time_to_intercept_s"]) if info["capture"] else None,
           "min_range_m": float(info["min_range_m"]), "steps": steps,
           "median_box_side_px": float(np.median(s_arr)), "in_view_fraction": float(np.mean(s_arr > 0))}
    if record:
        out["trace"] = trace
    return out


def env_defaults() -> dict[str, Any]:
    """What decides an episode beyond `BenchSettings`: the env's pursuer limits and the scenario defaults."""
    from simbench.envs.intercept import InterceptEnv

    env = InterceptEnv(render_events=False)
    try:
        return {"a_max_mps2": env.cfg.a_max_mps2, "v_max_mps": env.cfg.v_max_mps, "slew_dps": env.cfg.slew_dps,
                "capture_radius_m": env.capture_radius_m, "stride_us": env.stride_us, "look": env.look,
                "scenario": env.scenario.to_dict() if env.scenario is not None else None}
    finally:
        env.close()
