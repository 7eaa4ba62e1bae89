"""Agents for the simbench environments: a proportional-navigation pursuer and detector adapters.

Pursuer (`PNAgent`, for `simbench/Intercept-v0`), from the detections *available* in the observation:

1. bearing: the highest-score box's centre (u, v) → OpenCV ray ((u − cx)/fx, (v − cy)/fy, 1) → world direction
   through the camera pose at the time the boxes describe (``det_cam_orientation``);
2. range: from the box size and the known target size (bounding-sphere radius r, ``info["target_radius_m"]``):
   d = r / sin(atan(max(w, h) / 2 / f)) (the inverse of the oracle's sphere projection; a tight box of a learned
   detector is smaller than the sphere, so its ranges come out long);
3. target position estimate p̂ = camera position then + d · direction; line of sight from the interceptor now
   u = (p̂ − p) / |p̂ − p|, its rate u̇ by a finite difference over the step;
4. command a = N · V_c · u̇ + k_c · (V_des − v·u) · u (N = 3; V_c = max(v·u, 1 m/s) closing speed; the second
   term accelerates along the line of sight to `v_des_mps`, since pure PN only turns), scaled by a_max and
   clipped to norm 1. Without any detection yet: zero command; when detections stop it keeps the last p̂.

With ``predictor=EgoKalman()`` (`simbench.envs.ego`; the ``*-ego-kalman`` agents) step 3's p̂ is instead the
world-frame constant-velocity Kalman prediction at the current time t of the positions measured from every new
detection at the time it describes: ego-motion is removed through the camera pose that comes with the detection,
and the delay (and the time since the last detection) is bridged in the world frame, not in the image.

Detectors (the `Detector` protocol of `simbench.envs.intercept`): `GroundTruthDetector` (oracles),
`ModelDetector` (an RVT / ChronoFuse checkpoint from `chronofuse train`), `KalmanDetector` (wraps another detector
and extrapolates its boxes by Δ with `chronofuse.baselines.KalmanExtrapolator`), `EgoReprojectDetector` (wraps
another detector and re-projects its boxes into the camera at availability time with the interceptor's own camera
motion, `simbench.envs.ego.reproject_boxes`; the ``*-ego`` agents).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from chronofuse.errors import InputError
from chronofuse.io import BBOX_DTYPE
from chronofuse.units import DEFAULT_PERIOD_US
from simbench.envs.ego import EgoKalman, box_to_world, extrapolate_pose, reproject_boxes
from simbench.envs.intercept_world import rot_from_wxyz


def boxes_to_action(boxes: np.ndarray, max_boxes: int) -> dict:
    """`StreamingDetection-v0` action dict from `BBOX_DTYPE` boxes (highest scores first, at most K)."""
    K = int(max_boxes)
    order = np.argsort(-boxes["class_confidence"], kind="stable")[:K] if boxes.size else np.zeros(0, np.int64)
    b = boxes[order]
    n = int(b.size)
    out = {"boxes": np.zeros((K, 4), np.float32), "scores": np.zeros(K, np.float32),
           "classes": np.zeros(K, np.int64), "count": n}
    if n:
        out["boxes"][:n] = np.stack([b["x"], b["y"], b["w"], b["h"]], 1)
        out["scores"][:n] = np.clip(b["class_confidence"], 0, 1)
        out["classes"][:n] = b["class_id"]
    return out


class PNAgent:
    """Proportional navigation (module docstring) for `simbench/Intercept-v0`.

    Args:
        N: navigation constant (default 3). v_des_mps: desired speed along the line of sight (m/s; default: the
            env's v_max_mps from the reset info).
        k_close: gain (1/s) of the along-line-of-sight speed term.
        predictor: an `EgoKalman` (world-frame prediction of the target, module docstring) or None.
    Call ``reset(info)`` with the env's reset info (intrinsics, target radius, a_max), then ``act(obs)``.
    """

    def __init__(self, N: float = 3.0, v_des_mps: float | None = None, k_close: float = 4.0,
                 predictor: EgoKalman | None = None):
        if N <= 0 or (v_des_mps is not None and v_des_mps <= 0) or k_close <= 0:
            raise InputError("PN: N, v_des_mps and k_close must be > 0")
        self.N, self.k_close = float(N), float(k_close)
        self._v_des = None if v_des_mps is None else float(v_des_mps)
        self.predictor = predictor
        self.reset({})

    def reset(self, info: dict) -> None:
        intr = info.get("intrinsics", {})
        self.f = (float(intr.get("fx", 1.0)), float(intr.get("fy", 1.0)), float(intr.get("cx", 0.0)),
                  float(intr.get("cy", 0.0)))
        self.radius = float(info.get("target_radius_m", 0.15))
        self.a_max = float(info.get("a_max_mps2", 20.0))
        self.v_des = self._v_des if self._v_des is not None else float(info.get("v_max_mps", 10.0))
        self.p_hat: np.ndarray | None = None
        self.u_prev: np.ndarray | None = None
        self.t_prev: int | None = None
        self._det_t: int | None = None
        if self.predictor is not None:
            self.predictor.reset()

    def estimate(self, obs: dict) -> np.ndarray | None:
        """World position estimate of the target from the observation's best box (None without a box)."""
        if int(obs["det_count"]) < 1:
            return None
        return self._measure(obs)[0]

    def _measure(self, obs: dict) -> tuple[np.ndarray, np.ndarray, float]:
        return box_to_world(obs["det_boxes"][0], np.asarray(obs["det_cam_position"], np.float64),
                            rot_from_wxyz(obs["det_cam_orientation"]), self.f, self.radius)

    def act(self, obs: dict) -> np.ndarray:
        t = int(obs["t_us"][0])
        if self.predictor is None:
            est = self.estimate(obs)
            if est is not None:
                self.p_hat = est
        else:
            det_t = int(obs["det_t_us"][0])
            if int(obs["det_count"]) >= 1 and det_t >= 0 and det_t != self._det_t:
                self.predictor.update(det_t, *self._measure(obs))
                self._det_t = det_t
            pred = self.predictor.predict(t)
            if pred is not None:
                self.p_hat = pred
        if self.p_hat is None:
            return np.zeros(3, np.float32)
        p = np.asarray(obs["position"], np.float64)
        v = np.asarray(obs["velocity"], np.float64)
        los = self.p_hat - p
        n = float(np.linalg.norm(los))
        u = los / n if n > 1e-6 else (self.u_prev if self.u_prev is not None else np.array([1.0, 0, 0]))
        udot = np.zeros(3)
        if self.u_prev is not None and self.t_prev is not None and t > self.t_prev:
            udot = (u - self.u_prev) / ((t - self.t_prev) * 1e-6)
        self.u_prev, self.t_prev = u, t
        vc = max(float(v @ u), 1.0)
        a = self.N * vc * udot + self.k_close * (self.v_des - float(v @ u)) * u
        a = a / self.a_max
        m = float(np.linalg.norm(a))
        return (a / m if m > 1 else a).astype(np.float32)


class GroundTruthDetector:
    """Oracle: the geometric ground truth at t_k + `horizon_us`, available `latency_us` after t_k (score 1).

    (a) GT at t: ``GroundTruthDetector(0, 0)``; (b) GT delayed by Δ: ``GroundTruthDetector(Δ, 0)``;
    a perfect availability-time predictor: ``GroundTruthDetector(Δ, Δ)``.
    """

    def __init__(self, latency_us: int = 0, horizon_us: int = 0):
        if int(latency_us) < 0 or int(horizon_us) < 0 or int(horizon_us) > int(latency_us):
            raise InputError(f"oracle: need 0 <= horizon_us <= latency_us (got {horizon_us}, {latency_us})")
        self.latency_us, self.horizon_us = int(latency_us), int(horizon_us)

    def reset(self) -> None:
        pass

    def __call__(self, hist, t_us, ground_truth):
        b = ground_truth(int(t_us) + self.horizon_us).copy()
        b["t"] = int(t_us)
        return b


class ModelDetector:
    """A trained RVT / ChronoFuse checkpoint (``chronofuse train``) as an `InterceptEnv` detector.

    Args:
        checkpoint: path of ``last.pt`` / ``best.pt`` (`chronofuse.inference.load_checkpoint`).
        latency_us: time until its output is available (default Δ = 33333 µs).
        horizon_us: the time its boxes describe relative to t_k: 0 for RVT (trained on Y(t_k)), Δ for ChronoFuse
            (trained on Y(t_k + Δ)); default: Δ if the checkpoint's variant starts with "chronofuse", else 0.
        conf_threshold, nms_threshold: post-processing; device: torch device.
        resolution: the env camera's (W, H) px: a checkpoint trained on a simbench dataset of another resolution
            (its ``train_config.data_dir``/dataset.json), or one that cannot run at it, is an `InputError`.
    The model runs on the env's (20, H, W) histograms one step at a time, keeping its recurrent state.
    """

    def __init__(self, checkpoint: str | Path, latency_us: int = DEFAULT_PERIOD_US, horizon_us: int | None = None,
                 conf_threshold: float = 0.1, nms_threshold: float = 0.45, device: str = "cpu",
                 resolution: tuple[int, int] | None = None):
        import torch

        from chronofuse.inference import load_checkpoint

        self.model, self.train_cfg = load_checkpoint(checkpoint, map_location=device)
        variant = str(getattr(self.train_cfg, "variant", "rvt"))
        self.variant = variant
        self.latency_us = int(latency_us)
        self.horizon_us = int(horizon_us if horizon_us is not None else
                              (DEFAULT_PERIOD_US if variant.startswith("chronofuse") else 0))
        if self.horizon_us > self.latency_us:
            raise InputError("ModelDetector: horizon_us > latency_us would describe the future at availability")
        self.conf, self.nms = float(conf_threshold), float(nms_threshold)
        self.device = torch.device(device)
        if resolution is not None:
            self._check_resolution(checkpoint, int(resolution[0]), int(resolution[1]))
        self.reset()

    def _check_resolution(self, checkpoint, width: int, height: int) -> None:
        import json

        import torch

        data = Path(str(getattr(self.train_cfg, "data_dir", "") or "")) / "dataset.json"
        if data.is_file():
            try:
                cfg = json.loads(data.read_text()).get("config", {})
            except (OSError, ValueError):
                cfg = {}
            w, h = cfg.get("width"), cfg.get("height")
            if w is not None and h is not None and (int(w), int(h)) != (width, height):
                raise InputError(f"{checkpoint}: detector trained at {w}x{h} px, the camera renders "
                                 f"{width}x{height} (give --resolution {w}x{h} or a matching checkpoint)")
        try:
            with torch.no_grad():
                x = torch.zeros((1, 20, height, width), device=self.device)
                self.model(x, None, torch.tensor([True], device=self.device))
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"{checkpoint}: detector cannot run at {width}x{height} px "
                             f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None

    def reset(self) -> None:
        self.state = None
        self.first = True

    def __call__(self, hist: np.ndarray, t_us: int, ground_truth: Callable[[int], np.ndarray]) -> np.ndarray:
        import torch

        from chronofuse.inference import detections_to_boxes

        H, W = hist.shape[1:]
        with torch.no_grad():
            x = torch.from_numpy(np.ascontiguousarray(hist)).to(self.device).float()[None]
            out, self.state = self.model(x, self.state, torch.tensor([self.first], device=self.device))
            det = self.model.postprocess(out, conf_threshold=self.conf, nms_threshold=self.nms)[0]
        self.first = False
        return detections_to_boxes(det.cpu().numpy(), int(t_us), H, W)


class KalmanDetector:
    """Wrap a detector and extrapolate its boxes by `horizon_us` with a Kalman tracker (chronofuse.baselines).

    The wrapped detector's latency is kept; its boxes describe t_k + its horizon + `horizon_us`.
    """

    def __init__(self, inner, horizon_us: int = DEFAULT_PERIOD_US, config=None):
        from chronofuse.baselines import KalmanExtrapolator

        self.inner = inner
        self.kf = KalmanExtrapolator(config)
        self.latency_us = int(inner.latency_us)
        self.horizon_us = int(inner.horizon_us) + int(horizon_us)
        self._dh = int(horizon_us)
        if self.horizon_us > self.latency_us:
            raise InputError("KalmanDetector: extrapolating past the availability time is not causal here")

    def reset(self) -> None:
        self.inner.reset()
        self.kf.reset()

    def __call__(self, hist, t_us, ground_truth):
        det = np.asarray(self.inner(hist, t_us, ground_truth))
        return self.kf.step(int(t_us), det, self._dh) if det.dtype == BBOX_DTYPE else det


class EgoReprojectDetector:
    """Wrap a detector: its boxes re-projected into the camera at availability time t_k + `latency_us` with the
    interceptor's own camera motion (`simbench.envs.ego.reproject_boxes`, the range from the apparent size).

    `source`, the camera pose the wrapped detector's boxes are taken to be expressed in:

    * ``"cutoff"``: the pose at t_k, the end of the events it saw. Right for RVT (boxes of t_k in the camera of
      t_k) and for a predictor trained on ego-stabilised targets (`simbench.envs.ego_labels`: Y(t_k + Δ) seen from
      the camera of t_k). The re-projection adds the camera's motion over the latency, which the detector could
      not see.
    * ``"extrapolated"``: the pose at t_k + the wrapped detector's horizon, continued from the camera's constant
      angular and linear velocity over the last `rate_window_us` before t_k (`simbench.envs.ego.extrapolate_pose`).
      A ChronoFuse trained on ordinary rollout labels (each time labelled in the camera of that time) has to
      predict the camera's own motion over Δ from events up to t_k; the constant-rate continuation of the motion
      those events show is the best it can infer. The re-projection replaces that continuation by the motion
      that happened (slews that start, stop or saturate within Δ) — exactly so only if the network learnt the
      constant-rate continuation.

    The boxes keep their time t_k and describe t_k + the wrapped detector's horizon; ``frame_us = latency_us`` (the
    observation carries the camera pose at t_k + Δ). Boxes are not clipped, so a target near or past the image
    border keeps its centre and size; boxes behind the camera at t_k + Δ are dropped. With ``"cutoff"`` a
    world-frame consumer (the PN pursuer) computes the same target position from the re-projected box and the
    pose at t_k + Δ as from the original box and the pose at t_k (`simbench.envs.ego` module docstring).
    """

    SOURCES = ("cutoff", "extrapolated")

    def __init__(self, inner, source: str = "cutoff", rate_window_us: int = DEFAULT_PERIOD_US):
        if source not in self.SOURCES:
            raise InputError(f"EgoReprojectDetector: source must be one of {', '.join(self.SOURCES)}, got {source!r}")
        if int(rate_window_us) <= 0:
            raise InputError("EgoReprojectDetector: rate_window_us must be > 0")
        self.inner, self.source, self.rate_window_us = inner, source, int(rate_window_us)
        self.latency_us = int(inner.latency_us)
        self.horizon_us = int(inner.horizon_us)
        self.frame_us = self.latency_us
        self._camera: tuple | None = None

    def bind_camera(self, pose_at: Callable, intr: tuple[float, float, float, float], size: tuple[int, int],
                    radius_m: float) -> None:
        self._camera = (pose_at, tuple(float(v) for v in intr), float(radius_m))
        bind = getattr(self.inner, "bind_camera", None)
        if bind is not None:
            bind(pose_at, intr, size, radius_m)

    def reset(self) -> None:
        self.inner.reset()

    def source_pose(self, t_us: int):
        """The camera pose (position m, `Rotation`) the wrapped detector's boxes of t_k = `t_us` are taken in."""
        pose_at = self._camera[0]
        t = int(t_us)
        if self.source == "cutoff":
            return pose_at(t)
        t0 = max(t - self.rate_window_us, 0)
        return extrapolate_pose(pose_at(t0), pose_at(t), t - t0, self.horizon_us)

    def __call__(self, hist, t_us, ground_truth):
        if self._camera is None:
            raise InputError("EgoReprojectDetector: no camera bound (the env calls bind_camera at reset)")
        det = np.asarray(self.inner(hist, t_us, ground_truth))
        if det.dtype != BBOX_DTYPE or not det.size:
            return det
        pose_at, intr, radius = self._camera
        return reproject_boxes(det, self.source_pose(int(t_us)), pose_at(int(t_us) + self.frame_us), intr, radius)


class GatedDetector:
    """Wrap a detector with a track gate (tracking-by-detection's data association): of its boxes, in score order,
    it passes on only the first whose target position is physically reachable from the last box it passed on; a
    box the target cannot have become is dropped.

    Each box is turned into a world position with the camera pose of its frame (t_k + the wrapped detector's
    frame) and its range from the apparent size (`simbench.envs.ego.box_to_world`). With r₀ the range from that
    camera to the last accepted position X₀ (accepted at τ₀, s before) and reach = `v_rel_mps` · s + 0.5 m (the
    most the target can have moved relative to the camera), a box passes when its range lies in
    [(r₀ − reach) / `range_ratio`, `range_ratio` · (r₀ + reach)] and the angle between its bearing and X₀'s is at
    most atan(reach / r₀) + 1°. The first box of an episode passes; after `reacquire_s` without a passed box the
    highest-score box passes again (re-acquisition). Defaults: 60 m/s covers the interceptor's 33 m/s plus the
    target's 16 m/s at 4×; a range ratio of 3 covers the size jitter of 4–9 px boxes, while a false box on
    ego-motion clutter (tens of px wide, so a few metres away by its size) fails both tests. Every agent of
    `intercept-bench` sees its detector through this gate, the camera's pointing included.
    """

    def __init__(self, inner, range_ratio: float = 3.0, v_rel_mps: float = 60.0, reacquire_s: float = 1.0):
        if not range_ratio >= 1 or not v_rel_mps > 0 or not reacquire_s > 0:
            raise InputError("GatedDetector: need range_ratio >= 1, v_rel_mps > 0 and reacquire_s > 0")
        self.inner = inner
        self.range_ratio, self.v_rel_mps, self.reacquire_us = float(range_ratio), float(v_rel_mps), reacquire_s * 1e6
        self.latency_us = int(inner.latency_us)
        self.horizon_us = int(inner.horizon_us)
        frame = getattr(inner, "frame_us", None)
        self.frame_us = int(self.horizon_us if frame is None else frame)
        self._camera: tuple | None = None
        self._ref: tuple[int, np.ndarray] | None = None

    def bind_camera(self, pose_at: Callable, intr: tuple[float, float, float, float], size: tuple[int, int],
                    radius_m: float) -> None:
        self._camera = (pose_at, tuple(float(v) for v in intr), float(radius_m))
        bind = getattr(self.inner, "bind_camera", None)
        if bind is not None:
            bind(pose_at, intr, size, radius_m)

    def reset(self) -> None:
        self.inner.reset()
        self._ref = None

    def _passes(self, X: np.ndarray, b: np.ndarray, d: float, cam: np.ndarray, t_us: int) -> bool:
        t0, X0 = self._ref
        reach = self.v_rel_mps * max(t_us - t0, 0) * 1e-6 + 0.5
        v0 = X0 - cam
        r0 = float(np.linalg.norm(v0))
        if r0 < 1e-6:
            return True
        if not ((r0 - reach) / self.range_ratio <= d <= self.range_ratio * (r0 + reach)):
            return False
        cos = float(np.clip(b @ (v0 / r0), -1.0, 1.0))
        return np.arccos(cos) <= np.arctan2(reach, r0) + np.deg2rad(1.0)

    def __call__(self, hist, t_us, ground_truth):
        if self._camera is None:
            raise InputError("GatedDetector: no camera bound (the env calls bind_camera at reset)")
        det = np.asarray(self.inner(hist, t_us, ground_truth))
        if det.dtype != BBOX_DTYPE or not det.size:
            return det
        pose_at, intr, radius = self._camera
        cam, rot = pose_at(int(t_us) + self.frame_us)
        t_desc = int(t_us) + self.horizon_us
        for i in np.argsort(-det["class_confidence"], kind="stable"):
            box = np.array([det["x"][i], det["y"][i], det["w"][i], det["h"][i]], np.float64)
            if not (box[2] > 0 and box[3] > 0):
                continue
            X, b, d = box_to_world(box, cam, rot, intr, radius)
            if self._ref is None or self._passes(X, b, d, np.asarray(cam, np.float64), t_desc) \
                    or t_desc - self._ref[0] > self.reacquire_us:
                self._ref = (t_desc, X)
                return det[i:i + 1]
        return det[:0]


def run_episode(env, agent: PNAgent, seed: int | None = None, options: dict | None = None) -> dict:
    """One `Intercept-v0` episode with `agent`; returns the final info (+ ``steps``, ``return``)."""
    obs, info = env.reset(seed=seed, options=options)
    agent.reset(info)
    ret, steps = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(agent.act(obs))
        ret += r
        steps += 1
        if term or trunc:
            break
    out = dict(info)
    out.update(steps=steps, ret=ret)
    return out


__all__ = ["EgoKalman", "EgoReprojectDetector", "GatedDetector", "GroundTruthDetector", "KalmanDetector",
           "ModelDetector", "PNAgent",
           "boxes_to_action", "run_episode"]
