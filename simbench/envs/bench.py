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
episode, named by a hash of what decides it: `EPISODE_CACHE_VERSION`, the code's commit, the agent, the sha256 of
its checkpoint, speed, seed, `BenchSettings` and the env's defaults), and a rerun reads it instead of running the
episode again. Records round-trip exactly through JSON, so a resumed run writes the same results as an
uninterrupted one.

Statistics: capture rates with Wilson 95 % score intervals; paired differences of capture rate between each agent
and a reference agent (the delayed oracle when it ran, else the first agent) over the same episodes, with a 95 %
paired-bootstrap percentile interval (episodes resampled with replacement, `BOOTSTRAP_RESAMPLES` resamples, seed
0) and McNemar's discordant counts (episodes only A captured / only B captured).
"""

from __future__ import annotations

import hashlib
import io
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.errors import InputError
from chronofuse.fileio import atomic_write_bytes, atomic_write_json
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
DESCRIPTIONS = {"gt": "(a) PN + ground truth at t", "gt-delayed": "(b) PN + ground truth delayed by Δ",
                "gt-delayed-ego": "(b*) PN + GT delayed by Δ, re-projected into the camera at t (control)",
                "gt-delayed-kalman": "(b') PN + GT delayed by Δ + image-space Kalman to t_k+Δ",
                "gt-delayed-ego-kalman": "(b'') PN + GT delayed by Δ + ego-aware (world-frame) Kalman",
                "rvt": "(c) PN + RVT (latency Δ)",
                "rvt-ego": "(c*) PN + RVT, boxes re-projected into the camera at t_k+Δ",
                "rvt-kalman": "(d) PN + RVT + image-space Kalman to t_k+Δ",
                "rvt-ego-kalman": "(d') PN + RVT + ego-aware (world-frame) Kalman",
                "chronofuse": "(e) PN + ChronoFuse_1x (predicts t_k+Δ)",
                "chronofuse-ego": "(e*) PN + ChronoFuse_1x, own ego-motion prediction replaced by the camera's",
                "chronofuse-mix": "(f) PN + ChronoFuse_Mix (predicts t_k+Δ)",
                "chronofuse-mix-ego": "(f*) PN + ChronoFuse_Mix, own ego-motion prediction replaced by the camera's",
                "chronofuse-stab": "(g) PN + ChronoFuse_1x on ego-stabilised targets, re-projected from the camera "
                                   "of t_k"}
WILSON_Z = 1.959963984540054
BOOTSTRAP_RESAMPLES = 10_000
#: bump when an episode's record changes for the same key (agent, checkpoint, speed, seed, settings, commit)
EPISODE_CACHE_VERSION = 1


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
        det = make_detector(agent, s.horizon_us, None if ckpt is None else Path(ckpt), s.device, (s.width, s.height))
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


def run_tasks(tasks: list[tuple], workers: int, progress: str | None = None) -> list[dict[str, Any]]:
    """`run_one(*task)` for every task, in task order (`simbench.envs.parallel.run_parallel`; `progress`: the
    description of a progress bar on stderr, None for none)."""
    from simbench.envs.parallel import run_parallel

    return run_parallel(run_one, tasks, workers, progress)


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


def code_id() -> str:
    """The code's identity for the episode cache: the git commit of a clean checkout, else (uncommitted changes, or
    an installed package) the commit or ``no-git`` plus a hash of every ``.py`` file of chronofuse and simbench."""
    from importlib.util import find_spec

    from simbench.generate.dataset import git_commit

    commit = git_commit()
    if commit and not commit.endswith("-dirty"):
        return commit
    h = hashlib.sha256()
    for pkg in ("chronofuse", "simbench"):
        root = Path(find_spec(pkg).origin).parent
        for f in sorted(root.rglob("*.py")):
            h.update(f.relative_to(root.parent).as_posix().encode())
            h.update(f.read_bytes())
    return f"{commit or 'no-git'}+{h.hexdigest()[:16]}"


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


# ------------------------------------------------------------------------------------------------------- statistics
def wilson_interval(k: int, n: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (95 % for the default z); (0, 1) for n = 0. It holds
    k/n (exactly 0 below k = 0 and 1 above k = n, which float rounding of the closed form can miss)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return float(max(0.0, min(p, mid - half))), float(min(1.0, max(p, mid + half)))


def paired_difference(a: np.ndarray, b: np.ndarray, resamples: int = BOOTSTRAP_RESAMPLES,
                      seed: int = 0) -> dict[str, Any]:
    """Capture-rate difference mean(a) − mean(b) of two agents over the same episodes (bool arrays), its 95 %
    paired-bootstrap percentile interval and McNemar's discordant counts."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape or a.size == 0:
        raise InputError("paired_difference: need the same, non-empty episode list for both agents")
    d = a.astype(np.float64) - b.astype(np.float64)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, d.size, (resamples, d.size))
    boot = d[idx].mean(axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return {"difference": float(d.mean()), "ci95": [float(lo), float(hi)],
            "only_a": int(np.sum(a & ~b)), "only_b": int(np.sum(~a & b)), "episodes": int(d.size)}


def summarize(eps: list[dict]) -> dict:
    """Capture rate (+ Wilson 95 %), mean time to intercept (captures only, s), median miss distance (min range,
    m), crash rate, the ground truth's median longer box side (px; median, 10th and 90th percentile over the
    episodes of the per-episode median) and the mean fraction of steps with the target in view."""
    cap = np.array([e["capture"] for e in eps], bool)
    tti = np.array([e["time_to_intercept_s"] for e in eps if e["capture"]], float)
    side = np.array([e["median_box_side_px"] for e in eps], float)
    n = len(eps)
    return {"episodes": n, "captures": int(cap.sum()), "capture_rate": float(cap.mean()) if n else None,
            "capture_ci95": list(wilson_interval(int(cap.sum()), n)),
            "mean_time_to_intercept_s": float(np.mean(tti)) if tti.size else None,
            "median_miss_distance_m": float(np.median([e["min_range_m"] for e in eps])) if n else None,
            "crash_rate": float(np.mean([e["crash"] for e in eps])) if n else None,
            "box_side_px": {"median": float(np.median(side)), "p10": float(np.percentile(side, 10)),
                            "p90": float(np.percentile(side, 90))} if n else None,
            "in_view_fraction": float(np.mean([e["in_view_fraction"] for e in eps])) if n else None}


def run_bench(agents: list[tuple[str, Path | None]], speeds: list[float], episodes: int, settings: BenchSettings,
              workers: int = 1, cache_dir: Path | None = None, progress: bool = False) -> dict[str, Any]:
    """Run every (agent, checkpoint) at every speed for `episodes` episodes; with `cache_dir`, through the episode
    files there (module docstring: an interrupted run resumes), with `progress`, a progress bar on stderr.

    Returns {"rows": [{agent, speed, summarize(...)}], "episodes": {"agent@kx": records}, "paired": [{speed,
    agent, reference, paired_difference(...)}], "wall_s": this call's wall time (s), "episodes_from_cache": how
    many episodes were read from `cache_dir`, "episode_wall_s": the summed wall time of every episode when it ran
    (s; from the episode files; None without a cache), "settings"}. Every checkpoint is loaded (and checked against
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
        rb = np.array([e["capture"] for e in per_episode[f"{ref}@{float(k):g}x"]])
        for a in names:
            if a != ref:
                ra = np.array([e["capture"] for e in per_episode[f"{a}@{float(k):g}x"]])
                paired.append({"speed": float(k), "agent": a, "reference": ref, **paired_difference(ra, rb)})
    return {"rows": rows, "episodes": per_episode, "paired": paired, "wall_s": wall, "episodes_from_cache": cached,
            "episode_wall_s": episode_wall, "settings": asdict(settings)}


def format_table(rows: list[dict], paired: list[dict] | None = None) -> str:
    """Markdown table of the rows (and, given `paired`, the paired differences)."""
    def f(v, fmt):
        return "–" if v is None else format(v, fmt)
    lines = ["| agent | speed | episodes | capture rate [Wilson 95 %] | mean time to intercept (s) "
             "| median miss distance (m) | crash rate | target box side px (median; p10–p90) | in view |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["capture_ci95"]
        bs = r["box_side_px"]
        lines.append(f"| {DESCRIPTIONS[r['agent']]} | {r['speed']:g}x | {r['episodes']} | "
                     f"{f(r['capture_rate'], '.2f')} [{lo:.2f}, {hi:.2f}] | "
                     f"{f(r['mean_time_to_intercept_s'], '.2f')} | {f(r['median_miss_distance_m'], '.3f')} | "
                     f"{f(r['crash_rate'], '.2f')} | {bs['median']:.1f}; {bs['p10']:.1f}–{bs['p90']:.1f} | "
                     f"{r['in_view_fraction']:.2f} |")
    if paired:
        lines += ["", "Paired differences of capture rate (same episodes; 95 % paired-bootstrap interval; "
                  "McNemar discordant episodes):", "",
                  "| agent − reference | speed | difference [95 %] | only agent / only reference |",
                  "|---|---|---|---|"]
        for p in paired:
            lines.append(f"| {p['agent']} − {p['reference']} | {p['speed']:g}x | {p['difference']:+.2f} "
                         f"[{p['ci95'][0]:+.2f}, {p['ci95'][1]:+.2f}] | {p['only_a']} / {p['only_b']} |")
    return "\n".join(lines)


def plot(rows: list[dict], path: Path) -> None:
    """Capture rate (with Wilson intervals), time to intercept and miss distance against k, one line per agent
    (PNG, atomic)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for agent in dict.fromkeys(r["agent"] for r in rows):
        rr = sorted((r for r in rows if r["agent"] == agent), key=lambda r: r["speed"])
        k = [r["speed"] for r in rr]
        cap = np.array([r["capture_rate"] for r in rr], float)
        err = np.array([[c - r["capture_ci95"][0], r["capture_ci95"][1] - c] for c, r in zip(cap, rr)]).T
        axes[0].errorbar(k, cap, yerr=err, fmt="o-", capsize=3, label=DESCRIPTIONS[agent])
        for ax, key in zip(axes[1:], ("mean_time_to_intercept_s", "median_miss_distance_m")):
            ax.plot(k, [np.nan if r[key] is None else r[key] for r in rr], "o-")
    for ax, t in zip(axes, ("capture rate (Wilson 95 %)", "mean time to intercept (s)", "median miss distance (m)")):
        ax.set_xlabel("speed multiplier k")
        ax.set_title(t)
        ax.grid(alpha=0.3)
    axes[2].axhline(0.2, color="k", lw=0.8, ls="--")
    axes[0].set_ylim(0, 1.05)
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
