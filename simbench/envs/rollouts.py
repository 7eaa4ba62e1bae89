"""Pursuit rollouts recorded as an ordinary simbench dataset (``simbench intercept-rollouts``): training data from
the closed loop's own camera.

Each sequence is one `Intercept-v0` episode: the PN pursuer (`simbench.envs.agents.PNAgent`) driven by the ground
truth delayed by Δ, plus seeded exploration noise on its command (an Ornstein-Uhlenbeck process per axis, standard
deviation `noise` × a_max, correlation time `noise_tau_s`), until capture, crash or the time limit. Written per
sequence (docs/CONTRACTS.md "Dataset layout"; the extra file ``states.npy``, `STATE_DTYPE`):

    events.h5    every event the env rendered (its own DVS simulation at `substeps` frames per step)
    labels.npy   tight segmentation boxes of the target (simbench's label rules) at every step time t_k, seen from
                 the interceptor's camera at t_k
    states.npy   at every label time: camera (rig) pose, interceptor velocity, the command of the step starting
                 there, and the target's world position and velocity
    meta.json    the scene/source meta, the outcome (capture, crash, time to intercept, miss distance) and seeds
    future_labels_<Δ>.npy  (Δ = `RolloutConfig.horizon_us` > 0) the future boxes Y(t + Δ) seen from the camera at
                 t, rows at t + Δ (`simbench.envs.ego_labels`): ChronoFuse's ego-stabilised future targets

Reliability like ``simbench generate`` and with its helpers (`simbench.generate.dataset` / ``.pipeline`` /
``.plan``): sequence folders appear by an atomic rename once complete, a rerun skips them and deletes stale
partials, an output folder with another config is refused, one writer at a time (a lock file); seeds derive from
(dataset seed, sequence index) only, so the same command writes the same bytes whatever ``--workers``, and the
same sequence index is the same scene at every speed. Splits: a seeded assignment of the sequence indices. A rerun
adds a missing ``future_labels_<Δ>.npy`` to complete sequences (folders recorded before the file existed) and
rewrites no existing file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.classes import SYNTHETIC_CLASSES, synthetic_class_map
from chronofuse.errors import InputError
from chronofuse.fileio import atomic_write_json
from chronofuse.io import EventsWriter, save_labels
from chronofuse.units import DEFAULT_PERIOD_US

#: per label time of a rollout sequence (``states.npy``); times µs, positions m, velocities m/s, quaternion wxyz
STATE_DTYPE = np.dtype([("t", "<i8"), ("cam_position_m", "<f8", (3,)), ("cam_quat_wxyz", "<f8", (4,)),
                        ("velocity_mps", "<f8", (3,)), ("action", "<f4", (3,)),
                        ("target_position_m", "<f8", (3,)), ("target_velocity_mps", "<f8", (3,))])
GENERATOR_NAME = "simbench intercept-rollouts"


@dataclass(frozen=True)
class RolloutConfig:
    """A rollout dataset: `episodes` sequences × `speeds`; camera `width` × `height` px; episodes at most
    `duration_s` s; `horizon_us` the oracle's delay (µs); exploration `noise` (fraction of a_max) with correlation
    time `noise_tau_s` (s); `splits` train/val/test fractions; `dvs` preset; `substeps` frames per 33 ms step."""

    episodes: int = 8
    speeds: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0)
    width: int = 384
    height: int = 288
    duration_s: float = 8.0
    seed: int = 0
    horizon_us: int = DEFAULT_PERIOD_US
    noise: float = 0.3
    noise_tau_s: float = 0.3
    splits: tuple[float, float, float] = (0.8, 0.1, 0.1)
    dvs: str = "clean"
    scene: str = "intercept"
    substeps: int = 8

    def validate(self) -> None:
        from simbench.events import PRESETS

        if self.episodes < 1:
            raise InputError(f"--episodes must be >= 1, got {self.episodes}")
        if not self.speeds or any(not np.isfinite(k) or k <= 0 for k in self.speeds):
            raise InputError("--speeds must be positive")
        if len(set(self.speeds)) != len(self.speeds):
            raise InputError("--speeds: each speed once")
        if self.width < 8 or self.height < 8 or not (self.duration_s > 0) or self.horizon_us < 0:
            raise InputError("need a resolution of at least 8x8 px, --duration > 0 and --horizon-ms >= 0")
        if not (0 <= self.noise <= 1 and self.noise_tau_s > 0 and self.substeps >= 1):
            raise InputError("--noise must be in [0, 1], --noise-tau > 0 s")
        if len(self.splits) != 3 or min(self.splits) < 0 or abs(sum(self.splits) - 1) > 1e-6:
            raise InputError(f"--splits: three non-negative fractions summing to 1, got {list(self.splits)}")
        if self.dvs not in PRESETS:
            raise InputError(f"--dvs: one of {', '.join(PRESETS)}, got {self.dvs!r}")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["speeds"], d["splits"] = list(self.speeds), list(self.splits)
        return d

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()

    @property
    def speed_names(self) -> list[str]:
        from simbench.generate.config import speed_dirname
        return [speed_dirname(k) for k in self.speeds]


def plan(config: RolloutConfig) -> list[dict[str, Any]]:
    """Jobs (dicts: index, name, split, speed, rel_dir, seeds) ordered by index then speed."""
    from simbench.generate.config import speed_dirname
    from simbench.generate.plan import assign_splits, sequence_name, sequence_seeds

    splits = assign_splits(config.episodes, config.splits, config.seed)
    jobs = []
    for i in range(config.episodes):
        seeds = sequence_seeds(config.seed, i)
        for k in config.speeds:
            rel = f"{speed_dirname(k)}/{splits[i]}/{sequence_name(i)}"
            jobs.append({"index": i, "name": sequence_name(i), "split": splits[i], "speed": float(k),
                         "speed_name": speed_dirname(k), "rel_dir": rel, "seeds": seeds})
    return jobs


def _ou_noise(rng: np.random.Generator, n: np.ndarray, sigma: float, dt: float, tau: float) -> np.ndarray:
    a = np.exp(-dt / tau)
    return a * n + sigma * np.sqrt(1 - a * a) * rng.standard_normal(3)


def _record_state(env, t: int, action: np.ndarray, states: list, boxes: list) -> None:
    """Append the state row (`STATE_DTYPE`) and the target's boxes seen from the interceptor's camera at `t` µs."""
    from simbench.envs.intercept_world import quat_wxyz

    pos, rot = env._poses[t]
    tgt = env._src.object_states(t)[0]
    states.append((t, pos, quat_wxyz(rot), env._v.copy(), action, tgt["position_m"], tgt["velocity_mps"]))
    boxes.append(env._src.labels(t, camera_pose=(pos, quat_wxyz(rot))))


def _run_episode(env, config: RolloutConfig, job: dict[str, Any]) -> tuple[list, list, dict, int]:
    """One episode of the PN pursuer with OU exploration noise: (state rows, boxes, final info, duration µs)."""
    from simbench.envs.agents import PNAgent

    c = config
    rng = np.random.default_rng([int(job["seeds"]["dvs"]), 0xE7])
    obs, info = env.reset(seed=int(job["seeds"]["dvs"]), options={"scene_seed": int(job["seeds"]["scene"])})
    pn = PNAgent()
    pn.reset(info)
    noise = np.zeros(3)
    states: list = []
    boxes: list = []
    dt = env.stride_us * 1e-6
    while True:
        t = int(obs["t_us"][0])
        a = np.asarray(pn.act(obs), np.float64)
        noise = _ou_noise(rng, noise, c.noise, dt, c.noise_tau_s)
        a = a + noise
        m = float(np.linalg.norm(a))
        a = (a / m if m > 1 else a).astype(np.float32)
        _record_state(env, t, a, states, boxes)
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            _record_state(env, int(obs["t_us"][0]), np.zeros(3, np.float32), states, boxes)
            break
    return states, boxes, info, int(obs["t_us"][0]) + 1


def _states_array(states: list) -> np.ndarray:
    """State rows as a zero-initialised `STATE_DTYPE` array (padding bytes zero: same bytes every run)."""
    st = np.zeros(len(states), STATE_DTYPE)
    for i, row in enumerate(states):
        for name, v in zip(STATE_DTYPE.names, row):
            st[name][i] = v
    return st


def _rollout_meta(config: RolloutConfig, job: dict[str, Any], src_meta: dict, info: dict, duration: int,
                  stride_us: int, n_events: int, lab: np.ndarray, st: np.ndarray) -> dict[str, Any]:
    """``meta.json`` of a rollout sequence: the source's meta, the job, DVS, counts and the episode's outcome."""
    from simbench.events import DVSConfig
    from simbench.generate.pipeline import generator_record

    c = config
    meta = dict(src_meta)
    src_seeds, src_gen = meta.pop("seeds", None), meta.pop("generator", None)
    meta.update({
        "sequence": job["name"], "split": job["split"], "speed": job["speed"], "speed_name": job["speed_name"],
        "duration_us": duration, "label_hz": 1e6 / stride_us, "width": c.width, "height": c.height,
        "class_names": list(SYNTHETIC_CLASSES),
        "seeds": {"dataset": c.seed, "index": job["index"], "scene": job["seeds"]["scene"],
                  "dvs": job["seeds"]["dvs"], "source": src_seeds},
        "dvs": {"preset": c.dvs, **dataclasses.asdict(DVSConfig.preset(c.dvs))},
        "counts": {"events": n_events, "boxes": int(lab.size), "label_times": int(st.size)},
        "rollout": {"pursuer": "PN (N = 3) on ground truth delayed by horizon_us, plus OU exploration noise",
                    "horizon_us": c.horizon_us, "noise": c.noise, "noise_tau_s": c.noise_tau_s,
                    "capture": bool(info["capture"]), "crash": bool(info["crash"]),
                    "time_to_intercept_s": info["time_to_intercept_s"], "min_range_m": float(info["min_range_m"]),
                    "steps": int(st.size - 1), "states": "states.npy (simbench.envs.rollouts.STATE_DTYPE)"},
        "generator": {**generator_record(), "name": GENERATOR_NAME, "source": src_gen},
    })
    return meta


def record_rollout(config: RolloutConfig, job: dict[str, Any], folder: Path) -> dict[str, Any]:
    """Run one episode and write its files into `folder` (which exists). Returns the meta dict."""
    from simbench.envs.agents import GroundTruthDetector
    from simbench.envs.intercept import InterceptEnv
    from simbench.generate.pipeline import canonical_boxes

    c = config
    env = InterceptEnv(scene=c.scene, speed=job["speed"], width=c.width, height=c.height,
                       detector=GroundTruthDetector(c.horizon_us, 0), render_events=True, time_limit_s=c.duration_s,
                       dvs=c.dvs, substeps=c.substeps)
    writer = EventsWriter(folder / "events.h5", c.height, c.width)
    n_events = [0]

    def sink(ev: np.ndarray) -> None:
        writer.append(ev)
        n_events[0] += int(ev.size)

    env.event_sink = sink
    try:
        states, boxes, info, duration = _run_episode(env, c, job)
        writer.close(duration_us=duration)
        src_meta = dict(env._src.meta)
    except BaseException:
        writer.abort()
        raise
    finally:
        env.close()
    lab = canonical_boxes(boxes)
    save_labels(folder / "labels.npy", lab)
    st = _states_array(states)
    np.save(folder / "states.npy", st, allow_pickle=False)
    meta = _rollout_meta(c, job, src_meta, info, duration, env.stride_us, n_events[0], lab, st)
    atomic_write_json(folder / "meta.json", meta)
    _future_labels(c, folder)
    return meta


def _future_labels(config: RolloutConfig, folder: Path) -> None:
    """The sequence's ego-stabilised future labels for the rollout's Δ (none for Δ = 0: they are the labels)."""
    from simbench.envs.ego_labels import write_future_labels

    if config.horizon_us > 0:
        write_future_labels(folder, config.horizon_us)


def run_rollout_job(config: RolloutConfig, job: dict[str, Any], out_root: str) -> dict[str, Any]:
    """Write one sequence folder under `out_root` (skipped if complete) through a temporary folder + rename."""
    from simbench.generate.pipeline import TMP_PREFIX, is_complete

    final = Path(out_root) / job["rel_dir"]
    if is_complete(final) and (final / "states.npy").is_file():
        return {"rel_dir": job["rel_dir"], "skipped": True}
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f"{TMP_PREFIX}{job['name']}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        meta = record_rollout(config, job, tmp)
        os.rename(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"rel_dir": job["rel_dir"], "skipped": False, "rollout": meta["rollout"]}


def _record(config: RolloutConfig, jobs: list[dict], complete: bool, out: Path) -> dict[str, Any]:
    from simbench.generate.dataset import dataset_stats, git_commit
    from simbench.generate.pipeline import generator_record
    from simbench.generate.plan import SequenceJob

    seqs: dict[str, dict] = {}
    for j in jobs:
        seqs.setdefault(j["name"], {"split": j["split"], "seeds": j["seeds"]})
    splits = {s: sorted(n for n, v in seqs.items() if v["split"] == s) for s in ("train", "val", "test")}
    stats = None
    if complete:
        sj = [SequenceJob(j["index"], j["name"], j["split"], j["speed"], j["speed_name"], j["seeds"]["scene"],
                          j["seeds"]["dvs"], j["rel_dir"], {"duration_us": 0}) for j in jobs]
        stats = dataset_stats(out, sj)
        for sp in stats["per_speed"].values():
            for s in sp.values():
                s.pop("generation_s", None)           # wall times would make the record differ run to run
        outcomes = {}
        for j in jobs:
            r = json.loads((out / j["rel_dir"] / "meta.json").read_text())["rollout"]
            o = outcomes.setdefault(j["speed_name"], {"episodes": 0, "captures": 0, "crashes": 0})
            o["episodes"] += 1
            o["captures"] += int(r["capture"])
            o["crashes"] += int(r["crash"])
        stats["rollouts"] = outcomes
    return {"format": "simbench",
            "generator": {**generator_record(), "name": GENERATOR_NAME, "git_commit": git_commit()},
            "config": config.to_dict(), "config_sha256": config.digest(),
            "speeds": {n: k for n, k in zip(config.speed_names, config.speeds)},
            "seeds": {"dataset": config.seed, "sequences": {n: v["seeds"] for n, v in seqs.items()},
                      "derivation": "numpy SeedSequence(entropy=seed, spawn_key=(index, stream)); stream 0 scene, "
                                    "1 DVS and exploration noise, split permutation spawn_key=(2,)"},
            "splits": splits, "class_map": synthetic_class_map(),
            "states": "every sequence has states.npy (simbench.envs.rollouts.STATE_DTYPE, docs/CONTRACTS.md)",
            "complete": complete, "stats": stats}


def record_rollouts(config: RolloutConfig, out: str | Path, workers: int = 1,
                    progress: bool = False) -> dict[str, Any]:
    """Record (or resume) the rollout dataset of `config` under `out`; returns the ``dataset.json`` record.
    `progress`: a progress bar on stderr over the episodes still to record."""
    from simbench.envs.parallel import run_parallel
    from simbench.generate.dataset import DATASET_JSON, check_request, locked_output, read_dataset_json
    from simbench.generate.pipeline import is_complete

    out = check_request(config, out, workers)
    existing = read_dataset_json(out)
    if existing is not None and existing.get("generator", {}).get("name") != GENERATOR_NAME:
        raise InputError(f"{out} holds a dataset of {existing.get('generator', {}).get('name')!r}; refusing to write "
                         f"rollouts into it")
    jobs = plan(config)
    with locked_output(out, config):
        todo = [j for j in jobs if not is_complete(out / j["rel_dir"])]
        if read_dataset_json(out) is None or todo:
            atomic_write_json(out / DATASET_JSON, _record(config, jobs, False, out))
        order = sorted(todo, key=lambda j: (-j["speed"], j["index"]))
        run_parallel(run_rollout_job, [(config, j, str(out)) for j in order], int(workers),
                     "intercept-rollouts" if progress else None)
        for j in jobs:  # sequences recorded before the future-labels file existed get it; none is rewritten
            _future_labels(config, out / j["rel_dir"])
        rec = _record(config, jobs, True, out)
        atomic_write_json(out / DATASET_JSON, rec)
        return rec
