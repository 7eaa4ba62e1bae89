"""The interception benchmark behind ``simbench intercept-bench``: proportional-navigation pursuers
(`simbench.envs.agents.PNAgent`, N = 3) fed by different detectors on `Intercept-v0`, summarised per agent and speed.

    settings = BenchSettings(horizon_us=33333, width=384, height=288, duration_s=8.0)
    result = run_bench(agents=[("gt", None), ("rvt", Path("rvt.pt"))], speeds=[1, 4], episodes=50,
                       settings=settings, workers=2)
    format_table(result["rows"]); plot(result["rows"], "intercept.png")

Episode i uses ``reset(seed=seed + i)`` for every agent and speed: the same scenes for all agents. Episodes run in
`workers` spawned processes (they die with their parent: `simbench.generate.backends`' guard); every episode is
independent of the others and of the process it runs in, and results are put back in (agent, speed, episode)
order, so the output does not depend on `workers`. Units: times in s (time to intercept, time limit), distances in
m, Δ in µs, box sides in px.

Resuming: with a `cache_dir`, every finished episode's record is written there (atomically, one JSON file per
episode, named by a hash of what decides it: `EPISODE_CACHE_VERSION`, the code an episode runs (`code_id`: the
source of `simbench.envs.episode` and everything but `NOT_EPISODE_CODE`, and the rendering / inference libraries'
versions), the agent, the sha256 of its checkpoint, speed, seed, `BenchSettings` and the env's defaults), and a
rerun reads it instead of running the episode again, also after commits that touch only the statistics, tables,
CLIs or the study. Records round-trip exactly through JSON, so a resumed run writes the same results as an
uninterrupted one.

Statistics: capture rates with Wilson 95 % score intervals; paired differences of capture rate between each agent
and a reference agent (the delayed oracle when it ran, else the first agent) over the same episodes, with a 95 %
paired-bootstrap percentile interval (episodes resampled with replacement, `BOOTSTRAP_RESAMPLES` resamples, seed
0) and McNemar's discordant counts (episodes only A captured / only B captured); every predictive agent
(``rvt-*``, ``chronofuse*``) also against the plain RVT agent; the benchmark's targets
(`simbench.envs.bench_report.evaluate_targets`).
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import Any

from chronofuse.fileio import atomic_write_json
from simbench.envs.bench_report import (
    BOOTSTRAP_RESAMPLES,
    DESCRIPTIONS,
    WILSON_Z,
    captures,
    evaluate_targets,
    format_table,
    paired_difference,
    plot,
    summarize,
    wilson_interval,
)
from simbench.envs.episode import (
    AGENTS,
    EGO,
    LEARNED,
    REPROJECT,
    STABILISED,
    BenchSettings,
    env_defaults,
    make_detector,
    make_pursuer,
    run_one,
)

__all__ = ["AGENTS", "BOOTSTRAP_RESAMPLES", "DESCRIPTIONS", "EGO", "EPISODE_CACHE_VERSION", "LEARNED",
           "NOT_EPISODE_CODE", "REPROJECT", "STABILISED", "WILSON_Z", "BenchSettings", "code_id", "env_defaults",
           "episode_keys", "evaluate_targets", "format_table", "make_detector", "make_pursuer", "paired_difference",
           "plot", "read_episode", "run_and_keep", "run_bench", "run_one", "run_tasks", "summarize", "wilson_interval"]

#: bump when an episode's record changes for the same key (agent, checkpoint, speed, seed, settings, code)
EPISODE_CACHE_VERSION = 1
#: code that cannot change an episode's outcome, relative to the packages' parent folder (a folder ends in "/"):
#: the benchmark's orchestration, statistics and tables, the CLIs, the study, training, rollout recording and
#: videos. Edits there keep the episode cache; `tests/simbench/envs/test_envs_bench.py` checks that an episode
#: (oracle and learned) imports none of it.
NOT_EPISODE_CODE = ("chronofuse/cli/", "chronofuse/train/", "simbench/cli/", "simbench/study/",
                    "simbench/envs/bench.py", "simbench/envs/bench_report.py", "simbench/envs/video.py",
                    "simbench/envs/rollouts.py", "simbench/envs/ego_labels.py")
#: the libraries that render, simulate and infer: their versions are part of `code_id`
EPISODE_LIBRARIES = ("mujoco", "numpy", "scipy", "torch")


def run_tasks(tasks: list[tuple], workers: int, progress: str | None = None) -> list[dict[str, Any]]:
    """`run_one(*task)` for every task, in task order (`simbench.envs.parallel.run_parallel`; `progress`: the
    description of a progress bar on stderr, None for none)."""
    from simbench.envs.parallel import run_parallel

    return run_parallel(run_one, tasks, workers, progress)


def episode_code_files() -> dict[str, Path]:
    """The ``.py`` files of chronofuse and simbench that may decide an episode (all but `NOT_EPISODE_CODE`): their
    path relative to the packages' parent folder -> the file, sorted by that path."""
    from importlib.util import find_spec

    files = {}
    for pkg in ("chronofuse", "simbench"):
        root = Path(find_spec(pkg).origin).parent
        for f in sorted(root.rglob("*.py")):
            rel = f.relative_to(root.parent).as_posix()
            if not any(rel == x or (x.endswith("/") and rel.startswith(x)) for x in NOT_EPISODE_CODE):
                files[rel] = f
    return files


def code_id() -> str:
    """The identity of the code that decides an episode, for the episode cache: a hash of `episode_code_files`
    (path and bytes) and of the `EPISODE_LIBRARIES` versions. A commit that changes only what cannot change an
    episode (`NOT_EPISODE_CODE`: tables, statistics, CLIs, the study) keeps the cache, so a long benchmark resumes
    across commits; any other code change runs the episodes again."""
    h = hashlib.sha256()
    for rel, f in episode_code_files().items():
        h.update(rel.encode())
        h.update(f.read_bytes())
    for lib in EPISODE_LIBRARIES:
        try:
            h.update(f"{lib}=={metadata.version(lib)}".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{lib}==none".encode())
    return h.hexdigest()[:16]


def episode_keys(tasks: list[tuple], settings: BenchSettings) -> list[str]:
    """The cache key (sha256 hex) of every task ``(agent, ckpt, speed, seed, settings)`` of `run_bench`: the cache
    version, `code_id`, the settings, the loaded scene (so an edited scene file is another episode), the env's
    defaults, the agent, its checkpoint's sha256, speed and seed."""
    import dataclasses

    from chronofuse.fileio import file_sha256
    from simbench.scenes import load_scene

    shas: dict[str, str] = {}
    base = {"version": EPISODE_CACHE_VERSION, "code": code_id(), "settings": asdict(settings),
            "scene": dataclasses.asdict(load_scene(settings.scene)), "env": env_defaults()}
    keys = []
    for agent, ckpt, speed, seed, _ in tasks:
        if ckpt is not None and ckpt not in shas:
            shas[ckpt] = file_sha256(ckpt)
        payload = {**base, "agent": agent, "ckpt_sha256": None if ckpt is None else shas[ckpt],
                   "speed": float(speed), "seed": int(seed)}
        keys.append(hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest())
    return keys


def read_episode(path: Path) -> dict[str, Any] | None:
    """The episode file `path` (``{"record": run_one's record, "wall_s": what the episode took}``), None when it is
    missing or unreadable."""
    try:
        entry = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(entry, dict) and isinstance(entry.get("record"), dict)
    return entry if ok else None


def run_and_keep(path: str, agent: str, ckpt: str | None, speed: float, seed: int, s: BenchSettings
                 ) -> dict[str, Any]:
    """`run_one`, then its record and wall time (s) written atomically to the episode file `path`; returns that
    entry (`read_episode`'s form)."""
    t0 = time.perf_counter()
    entry = {"record": run_one(agent, ckpt, speed, seed, s), "wall_s": round(time.perf_counter() - t0, 3)}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, entry)
    return entry


def run_bench(agents: list[tuple[str, Path | None]], speeds: list[float], episodes: int, settings: BenchSettings,
              workers: int = 1, cache_dir: Path | None = None, progress: bool = False) -> dict[str, Any]:
    """Run every (agent, checkpoint) at every speed for `episodes` episodes; with `cache_dir`, through the episode
    files there (module docstring: an interrupted run resumes), with `progress`, a progress bar on stderr.

    Returns {"rows": [{agent, speed, summarize(...)}], "episodes": {"agent@kx": records}, "paired": [{speed,
    agent, reference, paired_difference(...)}] (each agent against the delayed oracle, the predictive ones also
    against RVT), "targets": evaluate_targets(...), "wall_s": this call's wall time (s), "episodes_from_cache":
    how many episodes were read from `cache_dir`, "episode_wall_s": the summed wall time of every episode when it
    ran (s; from the episode files; None without a cache), "settings"}. Every checkpoint is loaded (and checked against
    the resolution) before the first episode. Progress lines go to stderr.
    """
    for a, ck in agents:                       # load every checkpoint once here: a bad one fails before any work
        if a in LEARNED:
            make_detector(a, settings.horizon_us, ck, settings.device, (settings.width, settings.height))
    keys = [(a, ck, float(k)) for a, ck in agents for k in speeds]
    tasks = [(a, None if ck is None else str(ck), k, settings.seed + i, settings) for a, ck, k in keys
             for i in range(episodes)]
    t0 = time.perf_counter()
    desc = "intercept-bench episodes" if progress else None
    cached, episode_wall = 0, None
    if cache_dir is None:
        recs = run_tasks(tasks, workers, desc)
    else:
        from simbench.envs.parallel import run_parallel

        paths = [Path(cache_dir) / f"{t[0]}@{t[2]:g}x" / f"seed{t[3]}-{h[:16]}.json"
                 for t, h in zip(tasks, episode_keys(tasks, settings))]
        entries = [read_episode(p) for p in paths]
        todo = [i for i, e in enumerate(entries) if e is None]   # missing or unreadable: run (again) and replace
        cached = len(tasks) - len(todo)
        if cached:
            print(f"intercept-bench: {cached} of {len(tasks)} episodes from {cache_dir}", file=sys.stderr)
        for i, e in zip(todo, run_parallel(run_and_keep, [(str(paths[i]), *tasks[i]) for i in todo], workers, desc)):
            entries[i] = e
        recs = [e["record"] for e in entries]
        episode_wall = sum(float(e.get("wall_s", 0.0)) for e in entries)
    wall = time.perf_counter() - t0
    rows, per_episode = [], {}
    for j, (a, _, k) in enumerate(keys):
        eps = recs[j * episodes:(j + 1) * episodes]
        s = summarize(eps)
        rows.append({"agent": a, "speed": k, **s})
        per_episode[f"{a}@{k:g}x"] = eps
        print(f"intercept-bench: {a} {k:g}x: capture {s['captures']}/{s['episodes']} "
              f"[{s['capture_ci95'][0]:.2f}, {s['capture_ci95'][1]:.2f}], median box side "
              f"{s['box_side_px']['median']:.1f} px", file=sys.stderr)
    names = [a for a, _ in agents]
    ref = "gt-delayed" if "gt-delayed" in names else names[0]
    paired = []
    for k in speeds:
        # each agent against the reference; every predictive agent also against the plain detector
        pairs = [(a, ref) for a in names if a != ref]
        if "rvt" in names and ref != "rvt":
            pairs += [(a, "rvt") for a in names if a.startswith(("chronofuse", "rvt-"))]
        for a, b in pairs:
            diff = paired_difference(captures(per_episode, a, k), captures(per_episode, b, k))
            paired.append({"speed": float(k), "agent": a, "reference": b, **diff})
    return {"rows": rows, "episodes": per_episode, "paired": paired, "targets": evaluate_targets(per_episode, speeds),
            "wall_s": wall, "episodes_from_cache": cached, "episode_wall_s": episode_wall,
            "settings": asdict(settings)}


