"""Which camera frame do a ChronoFuse checkpoint's closed-loop boxes follow? A diagnostic of `intercept-bench`'s
``chronofuse`` agent on episode seeds that are not the benchmark's.

ChronoFuse is trained on Y(t_k + Δ), each label in the camera of its own time, so the ``chronofuse`` agent reads
its boxes in the camera pose of t_k + Δ (`ModelDetector`, horizon Δ). On the rollouts it trained on the camera
barely turns over one Δ (the target's centre moves a median ≈ 1 px per step), so a network that leaves the camera's
own motion out of its prediction is hardly penalised there. In the closed loop the camera follows the boxes
(``look="detection"``): a box read in the wrong pose turns the camera the wrong way, which moves the target in the
image, and so on. This probe flies the same checkpoint both ways, each behind the benchmark's track gate:

* ``t_k+Δ`` — the boxes read in the camera of t_k + Δ (what the benchmark's ``chronofuse`` agent does);
* ``t_k`` — the boxes read in the camera of t_k, the end of the events the network saw, and re-projected into
  that of t_k + Δ with the camera's own motion (`simbench.envs.agents.EgoReprojectDetector`, ``"cutoff"``; the
  frame the ``chronofuse-stab`` agent uses for its ego-stabilised targets).

Per mode: captures, crashes, the median per-step motion of the target's ground-truth box centre in the image (px;
how much the camera swings), and, over the steps with a box, the median distance of the box centre from the
ground truth at t_k + Δ in the camera of t_k + Δ (what the box claims to be) and from the ground truth at t_k in
the camera of t_k (what the network last saw). Writes ``frame.md`` and ``frame.json`` to ``--out``.

    .venv/bin/python benchmarks/intercept_frame.py --out results/intercept/frame          # 10 episodes, ~8 min
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from chronofuse.fileio import atomic_write_bytes, atomic_write_json

MODES = ("t_k+Δ", "t_k")


def _median(v: list[float]) -> float | None:
    return float(np.median(v)) if v else None


def _fmt(v: float | None) -> str:
    return "–" if v is None else f"{v:.1f}"


def _centre(g: np.ndarray) -> np.ndarray:
    return np.array([g["x"][0] + g["w"][0] / 2, g["y"][0] + g["h"][0] / 2], np.float64)


def run_mode(mode: str, ckpt: Path, speed: float, seeds: list[int]) -> list[dict]:
    """One episode per seed with the checkpoint's boxes read in `mode`'s camera (module docstring)."""
    from simbench.envs.agents import EgoReprojectDetector, GatedDetector, ModelDetector
    from simbench.envs.episode import BenchSettings, make_pursuer
    from simbench.envs.intercept import InterceptEnv
    from simbench.scenes import load_scene

    s = BenchSettings()
    det = ModelDetector(ckpt, latency_us=s.horizon_us, horizon_us=s.horizon_us, resolution=(s.width, s.height))
    if mode == "t_k":
        det = EgoReprojectDetector(det, "cutoff")
    env = InterceptEnv(scene=load_scene(s.scene), speed=speed, width=s.width, height=s.height,
                       detector=GatedDetector(det), render_events=True, time_limit_s=s.duration_s)
    out = []
    try:
        for seed in seeds:
            pn = make_pursuer("chronofuse")
            obs, info = env.reset(seed=int(seed))
            pn.reset(info)
            prev, moves, err_claim, err_seen = None, [], [], []
            while True:
                obs, _, term, trunc, info = env.step(pn.act(obs))
                t = int(obs["t_us"][0])
                g = env.ground_truth(t)
                small = g.size and max(g["w"][0], g["h"][0]) < 150      # whole-image boxes at contact: no centre
                c = _centre(g) if small else None
                if c is not None and prev is not None:
                    moves.append(float(np.linalg.norm(c - prev)))
                prev = c
                n = int(obs["det_count"])
                g0 = env.ground_truth(t - s.horizon_us) if t >= s.horizon_us else g[:0]
                if n and c is not None and g0.size and max(g0["w"][0], g0["h"][0]) < 150:
                    b = obs["det_boxes"][0]
                    cb = np.array([b[0] + b[2] / 2, b[1] + b[3] / 2], np.float64)
                    err_claim.append(float(np.linalg.norm(cb - c)))
                    err_seen.append(float(np.linalg.norm(cb - _centre(g0))))
                if term or trunc:
                    break
            out.append({"seed": int(seed), "capture": bool(info["capture"]), "crash": bool(info["crash"]),
                        "min_range_m": float(info["min_range_m"]), "steps_with_box": len(err_claim),
                        "gt_motion_px_per_step": _median(moves), "box_vs_gt_at_tk_plus_delta_px": _median(err_claim),
                        "box_vs_gt_at_tk_px": _median(err_seen)})
            print(f"intercept_frame: {mode} seed {seed}: {out[-1]}", file=sys.stderr, flush=True)
    finally:
        env.close()
    return out


def summary(eps: list[dict]) -> dict:
    def med(key):
        v = [e[key] for e in eps if e[key] is not None]
        return float(np.median(v)) if v else None
    return {"episodes": len(eps), "captures": sum(e["capture"] for e in eps), "crashes": sum(e["crash"] for e in eps),
            **{k: med(k) for k in ("gt_motion_px_per_step", "box_vs_gt_at_tk_plus_delta_px", "box_vs_gt_at_tk_px")}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ckpt", type=Path, default=Path("results/intercept-detectors/checkpoints/chronofuse.pt"))
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--seeds", type=int, nargs=2, default=[100, 110], metavar=("FIRST", "END"),
                    help="episode seeds FIRST..END-1 (default 100 110; the benchmark's are 0..49)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--report-only", action="store_true", help="rewrite frame.md from OUT/frame.json; run nothing")
    a = ap.parse_args(argv)
    if not a.ckpt.is_file():
        print(f"intercept_frame: no checkpoint {a.ckpt}", file=sys.stderr)
        return 2
    seeds = list(range(*a.seeds))
    if a.report_only:
        rec = json.loads((a.out / "frame.json").read_text())
        res, wall = rec["episodes"], float(rec["wall_s"])
    else:
        t0 = time.perf_counter()
        res = {m: run_mode(m, a.ckpt, a.speed, seeds) for m in MODES}
        wall = time.perf_counter() - t0
    rows = {m: summary(res[m]) for m in MODES}
    lines = ["# Which camera frame do ChronoFuse's closed-loop boxes follow?", "",
             f"Command: `.venv/bin/python benchmarks/intercept_frame.py --ckpt {a.ckpt} --speed {a.speed:g} "
             f"--seeds {a.seeds[0]} {a.seeds[1]} --out {a.out}` ({wall / 60:.1f} min). The same checkpoint, behind "
             f"the benchmark's track gate, on episode seeds {seeds[0]}–{seeds[-1]} at {a.speed:g}× (not the "
             "benchmark's); only the camera pose its boxes are read in differs (module docstring).", "",
             "| boxes read in the camera of | captures | crashes | target motion in the image, px/step (median) "
             "| box − GT at t_k+Δ, px | box − GT at t_k, px |", "|---|---|---|---|---|---|"]
    for m in MODES:
        r = rows[m]
        lines.append(f"| {m} | {r['captures']}/{r['episodes']} | {r['crashes']} | {_fmt(r['gt_motion_px_per_step'])} "
                     f"| {_fmt(r['box_vs_gt_at_tk_plus_delta_px'])} | {_fmt(r['box_vs_gt_at_tk_px'])} |")
    lines += ["", "Box − GT: the median over an episode's steps with a box of the distance between the box centre "
              "the pursuer sees and the ground truth's (at t_k+Δ in the camera of t_k+Δ; at t_k in the camera of "
              "t_k), then the median over episodes. In the t_k+Δ row that box is the network's own output; in the "
              "t_k row it is the output re-projected into the camera of t_k+Δ, so its first column is the one to "
              "read (the camera then turns ≈ 1 px a step, and the two columns nearly agree)."]
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(a.out / "frame.json", {"ckpt": str(a.ckpt), "speed": a.speed, "seeds": seeds,
                                              "summary": rows, "episodes": res, "wall_s": wall})
    atomic_write_bytes(a.out / "frame.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
