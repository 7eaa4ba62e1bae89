"""`simbench intercept-rollouts`: pursuit rollouts of `Intercept-v0` recorded as a simbench dataset (events, labels,
camera pose and interceptor state at every label time; `simbench.envs.rollouts`, docs/CONTRACTS.md).

    simbench intercept-rollouts --episodes 64 --speeds 1 2 3 4 --out data/intercept --workers 2

Deterministic (same command, same bytes, whatever --workers) and resumable (rerun the same command).
"""

from __future__ import annotations

import argparse
import json
import time

from chronofuse.cli.options import PERIOD_MS, ms_arg


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--episodes", type=int, default=8, help="sequences (episodes) per speed (default 8)")
    p.add_argument("--speeds", type=float, nargs="+", default=[1.0, 2.0, 3.0, 4.0],
                   help="speed multipliers k (folders speed_<k>x; default: 1 2 3 4, the study's)")
    p.add_argument("--out", required=True, help="output folder (resumed if it holds the same config)")
    p.add_argument("--workers", type=int, default=1, help="parallel episode processes (default 1)")
    p.add_argument("--resolution", default="384x288", help="camera WxH in px (default 384x288)")
    p.add_argument("--duration", type=float, default=8.0, help="episode time limit in s (default 8)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument("--horizon-ms", default=PERIOD_MS, help=f"Δ of the delayed oracle, ms (default {PERIOD_MS})")
    p.add_argument("--noise", type=float, default=0.3,
                   help="exploration noise: std of the OU noise on the command, fraction of a_max (default 0.3)")
    p.add_argument("--noise-tau", type=float, default=0.3, help="noise correlation time in s (default 0.3)")
    p.add_argument("--splits", type=float, nargs=3, default=[0.8, 0.1, 0.1], metavar=("TRAIN", "VAL", "TEST"),
                   help="split fractions summing to 1 (default: 0.8 0.1 0.1)")
    p.add_argument("--dvs", default="clean", help="DVS preset (default clean, the env's)")
    p.add_argument("--scene", default="intercept", help="scene name or YAML (default intercept)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from simbench.envs.rollouts import RolloutConfig, record_rollouts
    from simbench.generate.config import parse_resolution

    width, height = parse_resolution(args.resolution)
    cfg = RolloutConfig(episodes=int(args.episodes), speeds=tuple(float(k) for k in args.speeds), width=width,
                        height=height, duration_s=float(args.duration), seed=int(args.seed),
                        horizon_us=ms_arg(args.horizon_ms, "--horizon-ms"), noise=float(args.noise),
                        noise_tau_s=float(args.noise_tau), splits=tuple(float(s) for s in args.splits),
                        dvs=str(args.dvs), scene=str(args.scene))
    t0 = time.perf_counter()
    rec = record_rollouts(cfg, args.out, workers=args.workers, progress=not args.no_progress)
    st = rec.get("stats") or {}
    print(json.dumps({"out": str(args.out), "rollouts": st.get("rollouts"), "bytes": st.get("total_bytes"),
                      "config_sha256": rec["config_sha256"], "wall_s": round(time.perf_counter() - t0, 1)}))
    return 0
