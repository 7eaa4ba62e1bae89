"""`simbench intercept-bench`: proportional-navigation pursuers fed by different detectors on `Intercept-v0`.

    simbench intercept-bench --episodes 50 --speeds 1 2 4 [--agents gt gt-delayed ...] [--ckpt-dir DIR]
                             [--workers N] [--video] [--out DIR (default results/intercept/latest)]

Agents (all the same PN pursuer, N = 3, `simbench.envs.agents.PNAgent`; they differ in what they see):
  gt                     ground truth at t (zero latency)                         -- no events rendered
  gt-delayed             ground truth of t − Δ, available at t (latency Δ)         -- no events rendered
  gt-delayed-kalman      the same, extrapolated by Δ in the image (Kalman)         -- no events rendered
  gt-delayed-ego-kalman  the same, predicted in the world frame (simbench.envs.ego) -- no events rendered
  rvt / rvt-kalman / rvt-ego-kalman   RVT checkpoint, latency Δ, boxes describe t_k (+ the two predictors)
  chronofuse / chronofuse-mix         ChronoFuse_1x / ChronoFuse_Mix checkpoints, boxes describe t_k+Δ
  *-ego (gt-delayed-ego, rvt-ego, chronofuse-ego, chronofuse-mix-ego)
                         the base agent's boxes re-projected into the camera at availability time t_k+Δ with
                         the interceptor's own camera motion (simbench.envs.agents.EgoReprojectDetector): from
                         the camera of t_k (gt-delayed, rvt), or from the camera pose at t_k+Δ continued at its
                         rates before t_k, the ego motion ChronoFuse had to predict (chronofuse, chronofuse-mix)
  chronofuse-stab        ChronoFuse_1x trained on ego-stabilised future targets (t_k+Δ seen from the camera of
                         t_k; DataConfig.future_labels), re-projected from the camera of t_k into that of t_k+Δ
Checkpoints: ``--rvt-ckpt`` / ``--chronofuse-ckpt`` / ``--chronofuse-mix-ckpt`` / ``--chronofuse-stab-ckpt``, or
``--ckpt-dir DIR`` holding ``rvt.pt`` / ``chronofuse.pt`` / ``chronofuse-mix.pt`` / ``chronofuse-stab.pt`` (or
``<kind>/last.pt``, ``<kind>/best.pt``). Learned agents
without one are skipped (stderr); a bad checkpoint or one of another resolution is a one-line error (exit 2).
Episode i uses ``reset(seed=seed + i)`` for every agent and speed: the same scenes for all agents; the output does
not depend on ``--workers``. Every finished episode is kept in ``OUT/.episodes/`` or ``--cache-dir DIR`` (keyed by
the code an episode runs, agent, checkpoint sha256, speed, seed and settings; `simbench.envs.bench.code_id`):
rerunning an interrupted command resumes it with the same results, also after commits that change only the
tables, statistics, CLIs or the study (``--no-cache``: run every episode afresh, keep nothing). ``--video`` writes
``video/<agent>.mp4`` of episode ``--video-episode`` at the first speed for every agent.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from chronofuse.cli.options import PERIOD_MS, add_device, ms_arg, resolve_device
from chronofuse.errors import InputError
from chronofuse.fileio import atomic_write_bytes, atomic_write_json
from simbench.envs.bench import AGENTS, LEARNED, BenchSettings, env_defaults, format_table, plot, run_bench

#: default output: next to the committed record in results/intercept/, never over it
DEFAULT_OUT = Path("results/intercept/latest")
#: the finished episodes of a run, in its output folder (resuming; not part of the record)
CACHE_DIRNAME = ".episodes"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--episodes", type=int, default=50, help="episodes per agent and speed (default 50)")
    p.add_argument("--speeds", type=float, nargs="+", default=[1.0, 2.0, 4.0], help="speed multipliers k")
    p.add_argument("--agents", nargs="+", default=list(AGENTS), choices=AGENTS, metavar="AGENT",
                   help=f"agents to run (default: all; {', '.join(AGENTS)}); *-ego: the base agent's boxes "
                        "re-projected into the camera at availability time t_k+Δ with the camera's own motion "
                        "(from the camera of t_k for gt-delayed / rvt; from its constant-rate continuation to "
                        "t_k+Δ, the ego motion the network had to predict, for chronofuse / chronofuse-mix); "
                        "chronofuse-stab: a ChronoFuse trained on ego-stabilised targets, from the camera of t_k")
    p.add_argument("--ckpt-dir", type=Path, default=None, metavar="DIR",
                   help="folder with rvt.pt / chronofuse.pt / chronofuse-mix.pt / chronofuse-stab.pt (or rvt/last.pt, "
                        "chronofuse/best.pt, ...)")
    p.add_argument("--rvt-ckpt", type=Path, default=None, metavar="CKPT",
                   help="RVT checkpoint (rvt, rvt-ego, rvt-kalman, rvt-ego-kalman)")
    p.add_argument("--chronofuse-ckpt", type=Path, default=None, metavar="CKPT",
                   help="ChronoFuse_1x checkpoint (chronofuse, chronofuse-ego)")
    p.add_argument("--chronofuse-mix-ckpt", type=Path, default=None, metavar="CKPT",
                   help="ChronoFuse_Mix checkpoint (chronofuse-mix, chronofuse-mix-ego)")
    p.add_argument("--chronofuse-stab-ckpt", type=Path, default=None, metavar="CKPT",
                   help="ChronoFuse_1x checkpoint trained on ego-stabilised future targets (chronofuse-stab)")
    p.add_argument("--workers", type=int, default=1, help="parallel episode processes (default 1)")
    p.add_argument("--hfov", type=float, default=None, metavar="DEG",
                   help="replace the scene's horizontal field of view (deg; for lens sweeps)")
    p.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                   help="folder of the finished episodes an interrupted run resumes from (default OUT/.episodes)")
    p.add_argument("--no-cache", action="store_true",
                   help="do not read or write the episode files (--cache-dir): run every episode afresh")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--video", action="store_true", help="write video/<agent>.mp4 of one episode per agent")
    p.add_argument("--video-episode", type=int, default=0, help="episode index of the videos (default 0)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help=f"output folder (default {DEFAULT_OUT}; the committed record is results/intercept)")
    p.add_argument("--scene", default="intercept", help="scene name or YAML (default intercept)")
    p.add_argument("--seed", type=int, default=0, help="episode i uses reset(seed=SEED + i)")
    p.add_argument("--horizon-ms", default=PERIOD_MS,
                   help=f"Δ (ms): latency of delayed/learned agents (default {PERIOD_MS})")
    p.add_argument("--duration", type=float, default=8.0, help="episode time limit in s (default 8)")
    p.add_argument("--resolution", default="384x288", help="camera WxH in px (default 384x288, the scenario's)")
    add_device(p, "torch device for learned agents")


def _find_checkpoint(args, kind: str) -> Path | None:
    explicit = getattr(args, f"{kind.replace('-', '_')}_ckpt")
    if explicit is not None:
        if not explicit.is_file():
            raise InputError(f"--{kind}-ckpt {explicit}: not found")
        return explicit
    if args.ckpt_dir is not None:
        for cand in (args.ckpt_dir / f"{kind}.pt", args.ckpt_dir / kind / "last.pt", args.ckpt_dir / kind / "best.pt"):
            if cand.is_file():
                return cand
    return None


def run(args: argparse.Namespace) -> int:
    from simbench.envs.agents import PNAgent
    from simbench.generate.config import parse_resolution

    if args.episodes < 1:
        raise InputError(f"--episodes must be >= 1, got {args.episodes}")
    if args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.hfov is not None and not 5 <= args.hfov <= 150:
        raise InputError(f"--hfov must be in [5, 150] deg, got {args.hfov}")
    if not 0 <= args.video_episode:
        raise InputError(f"--video-episode must be >= 0, got {args.video_episode}")
    if any(not np.isfinite(k) or k <= 0 for k in args.speeds):
        raise InputError("--speeds must be positive")
    horizon_us = ms_arg(args.horizon_ms, "--horizon-ms")
    width, height = parse_resolution(args.resolution)
    if not (np.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration must be > 0 s, got {args.duration}")
    device = resolve_device(args.device)
    agents = []
    for a in dict.fromkeys(args.agents):
        ckpt = None
        if a in LEARNED:
            ckpt = _find_checkpoint(args, LEARNED[a])
            if ckpt is None:
                print(f"intercept-bench: skipping {a}: no {LEARNED[a]} checkpoint (give --ckpt-dir DIR or "
                      f"--{LEARNED[a]}-ckpt CKPT)", file=sys.stderr)
                continue
        agents.append((a, ckpt))
    if not agents:
        raise InputError("no agent to run")
    from simbench.envs.bench import run_one
    from simbench.envs.video import write_video

    settings = BenchSettings(horizon_us=horizon_us, width=width, height=height, duration_s=float(args.duration),
                             scene=str(args.scene), seed=int(args.seed), device=device,
                             hfov_deg=None if args.hfov is None else float(args.hfov))
    t_all = time.perf_counter()
    out = args.out
    cache_dir = args.cache_dir if args.cache_dir is not None else out / CACHE_DIRNAME
    res = run_bench(agents, args.speeds, args.episodes, settings, workers=args.workers,
                    cache_dir=None if args.no_cache else cache_dir, progress=not args.no_progress)
    table = format_table(res["rows"], res["paired"], res["targets"])
    print(table)
    out.mkdir(parents=True, exist_ok=True)
    defaults = env_defaults()
    config = {"episodes": args.episodes, "speeds": list(args.speeds), "agents": [a for a, _ in agents],
              "checkpoints": {a: str(c) for a, c in agents if c is not None}, "scene": str(args.scene),
              "seed": args.seed, "horizon_us": horizon_us, "time_limit_s": args.duration,
              "width": width, "height": height, "hfov_deg": args.hfov, "pn_navigation_constant": PNAgent().N,
              "env_defaults": defaults,
              "statistics": "Wilson 95 % score intervals; paired differences: 95 % paired-bootstrap percentile "
                            "interval (10 000 episode resamples, seed 0) and McNemar discordant counts"}
    atomic_write_json(out / "results.json", {"config": config, "rows": res["rows"], "paired": res["paired"],
                                             "targets": res["targets"], "episodes": res["episodes"]})
    cmd = " ".join(["simbench", "intercept-bench", *sys.argv[2:]])
    atomic_write_bytes(out / "table.md", (f"<!-- {json.dumps(config, sort_keys=True)} -->\n\n{table}\n").encode())
    plot(res["rows"], out / "intercept.png")
    if args.video:
        k = float(args.speeds[0])
        for a, ck in agents:
            rec = run_one(a, None if ck is None else str(ck), k, settings.seed + args.video_episode, settings,
                          record=True)
            v = write_video(rec["trace"], out / "video" / f"{a}.mp4", f"{a} {k:g}x seed {rec['seed']}")
            print(f"intercept-bench: video {a}: {v['frames']} frames", file=sys.stderr)
    ran = "" if res["episode_wall_s"] is None else (
        f"; {res['episodes_from_cache']} episode(s) from {cache_dir}, the episodes' own wall time summed "
        f"{res['episode_wall_s']:.1f} s")
    print(f"intercept-bench: wrote {out}/table.md, results.json, intercept.png in "
          f"{time.perf_counter() - t_all:.1f} s with {args.workers} worker(s){ran} ({cmd})", file=sys.stderr)
    return 0
