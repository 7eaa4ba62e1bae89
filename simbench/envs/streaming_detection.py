"""`simbench/StreamingDetection-v0`: score an agent's detections against the scene at their availability time."""

from __future__ import annotations

import time
from collections import OrderedDict, deque
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from chronofuse.classes import NUM_SYNTHETIC_CLASSES
from chronofuse.errors import InputError
from chronofuse.io import BBOX_DTYPE, EVENT_DTYPE
from chronofuse.representations import COUNT_CUTOFF, HISTOGRAM_CHANNELS, stacked_histogram
from chronofuse.viz import draw_truth_and_predictions, histogram_frame
from simbench.envs.common import STRIDE_US, T_MAX_US, dvs_config
from simbench.envs.scoring import f1_at_iou

LATENCY_MODES = ("fixed", "lognormal", "wallclock")
_BOX_LIM = 1.0e4


def action_to_boxes(action: dict, t_us: int, num_classes: int) -> np.ndarray:
    """Validated `BBOX_DTYPE` rows (t = `t_us`) of the first ``count`` entries of an action dict."""
    try:
        n = int(np.asarray(action["count"]).reshape(()))
        boxes = np.asarray(action["boxes"], np.float64)
        scores = np.asarray(action["scores"], np.float64).reshape(-1)
        classes = np.asarray(action["classes"]).reshape(-1)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"action: expected a dict with boxes, scores, classes, count ({exc})") from None
    K = boxes.shape[0] if boxes.ndim == 2 else -1
    if boxes.ndim != 2 or boxes.shape[1] != 4 or scores.size != K or classes.size != K or not 0 <= n <= K:
        raise InputError(f"action: boxes (K, 4), scores (K,), classes (K,), 0 <= count <= K; got boxes "
                         f"{boxes.shape}, scores {scores.shape}, classes {classes.shape}, count {n}")
    b, s, c = boxes[:n], scores[:n], classes[:n]
    if not (np.all(np.isfinite(b)) and np.all(np.isfinite(s))):
        raise InputError("action: non-finite box or score")
    if np.any(b[:, 2:] < 0) or np.any((c < 0) | (c >= num_classes)):
        raise InputError("action: negative box size or class outside the class map")
    out = np.zeros(n, BBOX_DTYPE)
    out["t"] = int(t_us)
    out["x"], out["y"], out["w"], out["h"] = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    out["class_id"] = c.astype(np.uint32)
    out["class_confidence"] = s
    return out


class _OnTheFly:
    """Events and labels of a `SequenceSource` simulated as time advances (adaptive render times)."""

    def __init__(self, src, dvs, seed: int, lambda_px: float):
        from simbench.events import EventSimulator

        self.src = src
        self.duration_us = src.duration_us
        self.sim = EventSimulator(src.height, src.width, dvs, seed=seed)
        self._times = src.sample_times(lambda_px)
        self._next = next(self._times)
        self._last = -1

    def _feed(self, t: int) -> np.ndarray:
        ev = self.sim.feed(self.src.render(int(t)).luminance, int(t))
        self._last = int(t)
        return ev

    def advance(self, t_us: int) -> list[np.ndarray]:
        """Events in (previous t, t_us], rendering the adaptive sample times in between and t_us itself."""
        out = []
        while self._next is not None and self._next <= t_us:
            out.append(self._feed(self._next))
            self._next = next(self._times, None)
        if self._last < t_us:
            out.append(self._feed(t_us))
        return out

    def labels(self, t_us: int) -> np.ndarray:
        return self.src.labels(int(t_us))

    def rgb(self, t_us: int) -> np.ndarray | None:
        return self.src.render(int(t_us), rgb=True).rgb

    def close(self) -> None:
        pass  # the source is owned (and cached across resets) by the env


class _FromDataset:
    """Events and labels of a generated sequence (`chronofuse.datasets.load_sequence`, simbench format)."""

    def __init__(self, seq):
        self.seq = seq
        self.duration_us = int(seq.duration_us)
        lab = seq.labels
        self.labels_all = lab
        hz = float((seq.meta or {}).get("label_hz", 0) or 0)
        if hz > 0:
            n = int(np.ceil(self.duration_us * hz / 1e6 - 1e-9))
            self.grid = np.round(np.arange(n) * 1e6 / hz).astype(np.int64)
        else:
            self.grid = np.unique(lab["t"]) if lab.size else np.zeros(1, np.int64)
        self.last_label_us = int(self.grid[-1]) if self.grid.size else 0
        self._t = -1

    def advance(self, t_us: int) -> list[np.ndarray]:
        ev = self.seq.read_events(self._t + 1, int(t_us) + 1)
        self._t = int(t_us)
        return [ev]

    def labels(self, t_us: int) -> np.ndarray:
        """Labels at the label time nearest `t_us` (restamped `t_us`)."""
        g = self.grid
        j = int(np.clip(np.searchsorted(g, t_us), 1, len(g) - 1)) if len(g) > 1 else 0
        if len(g) > 1 and abs(g[j - 1] - t_us) <= abs(g[j] - t_us):
            j -= 1
        rows = self.labels_all[self.labels_all["t"] == g[j]].copy()
        rows["t"] = int(t_us)
        return rows

    def rgb(self, t_us: int) -> np.ndarray | None:
        return None

    def close(self) -> None:
        close = getattr(self.seq, "close", None)
        if callable(close):
            close()


class StreamingDetectionEnv(gym.Env):
    """
    ## Description
    Streaming detection scored at availability time. The environment plays an event sequence, one stride
    (`stride_us`, default 33.333 ms) per step: a `simbench` scene simulated on the fly (MuJoCo render at adaptive
    sample times between steps → `EventSimulator`), or a generated dataset sequence (``reset(options=...)``).
    At step k the agent sees the events up to t_k and answers with its detections; they are *used* at
    t_k + L_k (the latency: fixed Δ, drawn from a distribution in simulated time, or measured on the wall clock)
    and are scored against the ground truth at that time. A detector that ignores its own latency is scored
    against a scene that has already moved on (Gymnasium's `DelayObservation` only delays whole steps).

    ## Action Space
    ``Dict``: ``boxes`` ``Box((K, 4), float32)`` x, y, w, h px (top-left corner; x, y in ±1e4, w, h in
    [0, 1e4]); ``scores``
    ``Box(0, 1, (K,), float32)``; ``classes`` ``MultiDiscrete([3] * K)`` (0 drone, 1 bird, 2 insect);
    ``count`` ``Discrete(K + 1)``: the first ``count`` rows are the detections, the rest is ignored. K =
    `max_boxes` (default 16). Use `simbench.envs.agents.boxes_to_action` to build one from `BBOX_DTYPE` boxes.

    ## Observation Space
    ``Dict``: ``events`` ``Box(0, 10, (20, H, W), uint8)``, RVT stacked histogram (10 bins x 2 polarities, counts
    clipped at 10: bounds that RL libraries do not take for an 8-bit image) of the events in (t_k − window_us, t_k];
    ``t_us`` ``Box(0, 3.6e9, (1,), int64)``: t_k (µs). `simbench.envs.wrappers` gives a flat Box action and float32
    observations for RL libraries (Stable-Baselines3: ``examples/sb3_smoke.py``).

    ## Rewards
    F1 at IoU ≥ 0.5 (`iou_threshold`) of the step's detections against the ground truth at t_k + L_k: greedy
    matching in descending score, same class only; F1 = 2TP / (2TP + FP + FN); 1.0 when both are empty. So the
    reward is in [0, 1] and an oracle of the ground truth at the availability time earns 1 every step.

    ## Starting State
    On the fly: scene layout and motion from a scene seed drawn from ``self.np_random`` (``reset(seed=...)``) unless
    ``options["scene_seed"]`` is given; the event simulator's noise seed comes from ``self.np_random`` too. From a
    dataset: ``reset(options={"dataset": path, "sequence": name})`` plays ``path/name`` (or ``path`` itself without
    ``sequence``), read with ``chronofuse.datasets.load_sequence(..., format="simbench")``; its resolution must be
    the env's (`width`, `height`). Ground truth between label times: the nearest label time.
    The first step is t_0 = `window_us` (a full first window).

    ## Episode End
    Terminated when the sequence has no further step whose availability time is covered by ground truth
    (t_{k+1} + max latency > duration). No truncation. At the last step ``info["episode"]`` holds the episode's
    streaming AP from ``chronofuse.eval.evaluate_streaming`` (``sAP``, ``sAP50``, ``sAP75``, percent; None when
    undefined) of every step's detections paired with the ground truth at its own t_k + L_k, and the mean reward.
    Every step's ``info``: ``latency_us`` (L_k), ``t_available_us``, ``f1``, ``tp``, ``fp``, ``fn``, ``n_gt``.

    ## Arguments
    ``gymnasium.make("simbench/StreamingDetection-v0", scene="mixed", speed=1.0, width=128, height=96,
    duration_us=2_000_000, horizon_us=33333, latency="fixed", ...)``:
    * `scene`, `speed`, `width`, `height`, `duration_us`, `label_hz` (unused on the fly: labels are exact at any
      time), `lambda_px` (adaptive render threshold, px), `dvs` ("clean" | "noisy" | "realistic" | `DVSConfig`).
    * `stride_us` (step), `window_us` (histogram window, default = stride), `max_boxes` K, `iou_threshold`.
    * `latency`: "fixed" (L_k = `horizon_us` = Δ, default 33333 µs); "lognormal" (L_k = `horizon_us` ·
      exp(σ·N(0,1)), σ = `latency_sigma`, drawn from ``self.np_random``, clipped to `max_latency_us`, default
      4·Δ): deterministic given the seed; "wallclock" (L_k = the wall-clock time the agent took between receiving
      the observation and calling ``step``, clipped to `max_latency_us`): NOT deterministic, so it is also
      registered as its own id, ``simbench/StreamingDetectionWallClock-v0`` (``nondeterministic=True``).
    * `render_mode`: "rgb_array": the camera frame at t_k (on the fly; the event histogram for datasets) with the
      ground truth at t_k in green and the last action's detections in red.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}
    #: scenes (SequenceSource, with their GL contexts) kept for reuse across resets
    SOURCE_CACHE = 3

    def __init__(self, scene: Any = "mixed", speed: float = 1.0, width: int = 128, height: int = 96,
                 duration_us: int = 2_000_000, stride_us: int = STRIDE_US, window_us: int | None = None,
                 horizon_us: int = STRIDE_US, latency: str = "fixed", latency_sigma: float = 0.3,
                 max_latency_us: int | None = None, max_boxes: int = 16, iou_threshold: float = 0.5,
                 lambda_px: float = 1.0, dvs: Any = "clean", label_hz: float = 60.0,
                 num_classes: int = NUM_SYNTHETIC_CLASSES, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode {render_mode!r}: supported: rgb_array")
        if latency not in LATENCY_MODES:
            raise InputError(f"latency {latency!r}: expected one of {', '.join(LATENCY_MODES)}")
        self.scene, self.speed = scene, float(speed)
        self.width, self.height = int(width), int(height)
        self.duration_us = int(duration_us)
        self.stride_us = int(stride_us)
        self.window_us = int(window_us if window_us is not None else stride_us)
        self.horizon_us = int(horizon_us)
        if self.stride_us <= 0 or self.window_us <= 0 or self.horizon_us < 0:
            raise InputError("stride_us and window_us must be > 0, horizon_us >= 0")
        if not 0 < self.duration_us <= T_MAX_US:
            raise InputError(f"duration_us must be in (0, {T_MAX_US}], got {duration_us}")
        self.latency = latency
        self.latency_sigma = float(latency_sigma)
        self.max_latency_us = int(max_latency_us if max_latency_us is not None else max(4 * self.horizon_us,
                                                                                        self.stride_us))
        if self.max_latency_us < self.horizon_us:
            raise InputError("max_latency_us must be >= horizon_us")
        self.iou_threshold = float(iou_threshold)
        self.lambda_px = float(lambda_px)
        self.dvs = dvs_config(dvs)
        self.label_hz = float(label_hz)
        self.num_classes = int(num_classes)
        self.K = int(max_boxes)
        if self.K < 1:
            raise InputError("max_boxes must be >= 1")
        self.render_mode = render_mode
        K = self.K
        low = np.tile(np.array([-_BOX_LIM, -_BOX_LIM, 0.0, 0.0], np.float32), (K, 1))
        self.action_space = spaces.Dict({
            "boxes": spaces.Box(low, np.full((K, 4), _BOX_LIM, np.float32), (K, 4), np.float32),
            "scores": spaces.Box(0.0, 1.0, (K,), np.float32),
            "classes": spaces.MultiDiscrete([self.num_classes] * K),
            "count": spaces.Discrete(K + 1),
        })
        self.observation_space = spaces.Dict({
            "events": spaces.Box(0, COUNT_CUTOFF, (HISTOGRAM_CHANNELS, self.height, self.width), np.uint8),
            "t_us": spaces.Box(0, T_MAX_US, (1,), np.int64),
        })
        self._data = None
        self._sources: OrderedDict = OrderedDict()

    # ------------------------------------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        if self._data is not None:
            self._data.close()
            self._data = None
        scene_seed = int(self.np_random.integers(0, 2**31 - 1))
        sim_seed = int(self.np_random.integers(0, 2**31 - 1))
        if "dataset" in options:
            from chronofuse.datasets import load_sequence

            path = Path(options["dataset"])
            if options.get("sequence") is not None:
                path = path / str(options["sequence"])
            seq = load_sequence(path, format="simbench")
            if (seq.height, seq.width) != (self.height, self.width):
                raise InputError(f"{path}: sequence is {seq.width}x{seq.height}, env is {self.width}x{self.height}")
            self._data = _FromDataset(seq)
            self._name = str(seq.name)
            end_us = min(self._data.duration_us, self._data.last_label_us)
            if end_us > T_MAX_US:
                raise InputError(f"{path}: sequences longer than {T_MAX_US / 3.6e9:g} h are not supported")
        else:
            from simbench.sequence import SequenceSource

            scene_seed = int(options.get("scene_seed", scene_seed))
            # the last few scenes are kept: a scene's state is a closed-form function of t, so reuse is exact
            src = self._sources.pop(scene_seed, None)
            if src is None:
                src = SequenceSource(self.scene, seed=scene_seed, speed=self.speed, width=self.width,
                                     height=self.height, duration_us=self.duration_us, label_hz=self.label_hz)
            self._sources[scene_seed] = src
            while len(self._sources) > self.SOURCE_CACHE:
                self._sources.popitem(last=False)[1].close()
            self._data = _OnTheFly(src, self.dvs, sim_seed, self.lambda_px)
            self._name = f"{src.cfg.name}_seed{scene_seed}_k{self.speed:g}"
            end_us = self._data.duration_us
        self._end_us = int(end_us)
        self._t = self.window_us
        if self._t + self.max_latency_us > self._end_us:
            raise InputError(f"sequence of {self._end_us} µs is too short for one step "
                             f"(window {self.window_us} µs + latency {self.max_latency_us} µs)")
        self._events: deque = deque()
        self._preds: list[np.ndarray] = []
        self._gts: list[np.ndarray] = []
        self._steps: list[int] = []
        self._rewards: list[float] = []
        self._last_pred = np.zeros(0, BBOX_DTYPE)
        obs = self._observe()
        self._obs_wall = time.perf_counter()
        return obs, {"sequence": self._name, "scene_seed": scene_seed, "t_us": self._t,
                     "stride_us": self.stride_us, "horizon_us": self.horizon_us, "latency": self.latency}

    def step(self, action):
        if self._data is None:
            raise RuntimeError("call reset() before step()")
        wall_us = int((time.perf_counter() - self._obs_wall) * 1e6)
        pred = action_to_boxes(action, self._t, self.num_classes)
        lat = self._draw_latency(wall_us)
        t_av = self._t + lat
        gt = self._data.labels(t_av)
        f1, tp, fp, fn = f1_at_iou(pred, gt, self.iou_threshold)
        gt_k = gt.copy()
        gt_k["t"] = self._t  # paired with step t_k (see Episode End)
        self._preds.append(pred)
        self._gts.append(gt_k)
        self._steps.append(self._t)
        self._rewards.append(f1)
        self._last_pred = pred
        info = {"t_us": self._t, "latency_us": lat, "t_available_us": t_av, "f1": f1, "tp": tp, "fp": fp, "fn": fn,
                "n_gt": int(gt.size)}
        nxt = self._t + self.stride_us
        terminated = nxt + self.max_latency_us > self._end_us
        if terminated:
            info["episode"] = self.episode_metrics()
        else:
            self._t = nxt
        obs = self._observe()
        self._obs_wall = time.perf_counter()
        return obs, float(f1), bool(terminated), False, info

    def _draw_latency(self, wall_us: int) -> int:
        if self.latency == "fixed":
            return self.horizon_us
        if self.latency == "lognormal":
            lat = self.horizon_us * float(np.exp(self.latency_sigma * self.np_random.standard_normal()))
        else:
            lat = wall_us
        return int(np.clip(round(lat), 0, self.max_latency_us))

    def episode_metrics(self) -> dict:
        """Streaming AP (chronofuse.eval, fixed pairing of each step with its own availability-time GT)."""
        from chronofuse.eval import evaluate_streaming

        steps = np.asarray(self._steps, np.int64)
        preds = np.concatenate(self._preds) if self._preds else np.zeros(0, BBOX_DTYPE)
        gts = np.concatenate(self._gts) if self._gts else np.zeros(0, BBOX_DTYPE)
        res = {"n_steps": int(steps.size), "mean_reward": float(np.mean(self._rewards)) if self._rewards else None,
               "sAP": None, "sAP50": None, "sAP75": None}
        if steps.size and (preds.size or gts.size):
            r = evaluate_streaming({self._name: preds}, {self._name: gts}, horizon_us=0,
                                   label_times={self._name: steps}, step_times={self._name: steps})
            res.update(sAP=r["sAP"], sAP50=r["sAP50"], sAP75=r["sAP75"], per_class=r["per_class"])
        return res

    def ground_truth(self, t_us: int) -> np.ndarray:
        """Ground-truth boxes (BBOX_DTYPE) at `t_us` (exact on the fly; nearest label time from a dataset).
        For oracles and tests: an honest agent does not call it."""
        if self._data is None:
            raise RuntimeError("call reset() first")
        return self._data.labels(int(t_us))

    # ------------------------------------------------------------------------------------------------ helpers
    def _observe(self) -> dict:
        for ev in self._data.advance(self._t):
            if ev.size:
                self._events.append(ev)
        lo = self._t - self.window_us
        while self._events and self._events[0]["t"][-1] <= lo:
            self._events.popleft()
        if self._events:
            ev = np.concatenate(list(self._events))
            ev = ev[(ev["t"] > lo) & (ev["t"] <= self._t)]
            hist = stacked_histogram(ev.astype(EVENT_DTYPE, copy=False), self.height, self.width)
        else:
            hist = np.zeros((HISTOGRAM_CHANNELS, self.height, self.width), np.uint8)
        self._hist = hist
        return {"events": hist, "t_us": np.array([self._t], np.int64)}

    def render(self):
        if self.render_mode != "rgb_array" or self._data is None:
            return None
        img = self._data.rgb(self._t)
        if img is None:
            img = histogram_frame(self._hist, rgb=True)
        return draw_truth_and_predictions(img, self._data.labels(self._t), self._last_pred, rgb=True)

    def _close_source(self) -> None:
        while self._sources:
            self._sources.popitem()[1].close()

    def close(self):
        if self._data is not None:
            self._data.close()
            self._data = None
        self._close_source()
