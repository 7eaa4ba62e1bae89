"""Which camera frame do a ChronoFuse checkpoint's closed-loop boxes follow? A diagnostic of `intercept-bench`'s
``chronofuse`` agent, and what reading them in the right frame gives.

ChronoFuse is trained on Y(t_k + Δ), each label in the camera of its own time, so the ``chronofuse`` agent reads
its boxes in the camera pose of t_k + Δ (`ModelDetector`, horizon Δ). On the rollouts it trained on the camera
barely turns over one Δ (the target's box moves a median ≈ 1 px per step: ``simbench inspect``'s px/s in
the intercept detectors' data.md), so a network that leaves the camera's
own motion out of its prediction is hardly penalised there. In the closed loop the camera follows the boxes
(``look="detection"``): a box read in the wrong pose turns the camera the wrong way, which moves the target in the
image, and so on. This probe flies the same checkpoint both ways, each behind the benchmark's track gate, with the
benchmark's env, settings (`simbench.envs.episode.BenchSettings` defaults) and pursuer:

* ``t_k+Δ`` — the boxes read in the camera of t_k + Δ (what the benchmark's ``chronofuse`` agent does);
* ``t_k`` — the boxes read in the camera of t_k, the end of the events the network saw, and re-projected into
  that of t_k + Δ with the camera's own motion (`simbench.envs.agents.EgoReprojectDetector`, ``"cutoff"``; the
  frame the ``chronofuse-stab`` agent uses for its ego-stabilised targets).

Per mode and speed: captures (Wilson 95 %), crashes, the median per-step motion of the target's ground-truth box
centre in the image (px; how much the camera swings), and, over the steps with a box, the median distance of the
box centre the pursuer sees from the ground truth at t_k + Δ in the camera of t_k + Δ (what the box claims to be)
and from the ground truth at t_k in the camera of t_k (what the network last saw). With ``--compare`` (a
benchmark's ``results.json`` run with the same settings, e.g. ``results/intercept/results.json``) and seeds that
are the benchmark's, also the paired difference of capture rate against ``--compare-agent`` over the same
episodes (`simbench.envs.bench_report.paired_difference`). Writes ``frame.md`` and ``frame.json`` to ``--out``.

    # the diagnostic: 10 episodes the benchmark does not use, 1x, both frames (~12 min on 2 cores)
    .venv/bin/python benchmarks/intercept_frame.py --out results/intercept/frame
    # the benchmark's 50 episodes at 1x / 2x / 4x in the camera of t_k, against its RVT agent
    .venv/bin/python benchmarks/intercept_frame.py --modes t_k --speeds 1 2 4 --seeds 0 50 --workers 2 \\
        --compare results/intercept/results.json --compare-agent rvt chronofuse --out results/intercept/frame-bench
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
_ENV: dict = {}


def _median(v: list[float]) -> float | None:
    return float(np.median(v)) if v else None


def _fmt(v: float | None) -> str:
    return "–" if v is None else f"{v:.1f}"


def _centre(g: np.ndarray) -> np.ndarray:
    return np.array([g["x"][0] + g["w"][0] / 2, g["y"][0] + g["h"][0] / 2], np.float64)


def _env(mode: str, ckpt: str, speed: float):
    """The env of (`mode`, `ckpt`, `speed`), one per process at a time (GL context, detector state)."""
    from simbench.envs.agents import EgoReprojectDetector, GatedDetector
    from simbench.envs.episode import BenchSettings, make_detector
    from simbench.envs.intercept import InterceptEnv
    from simbench.scenes import load_scene

    key = (mode, ckpt, float(speed))
    if key not in _ENV:
        for old in list(_ENV):
            _ENV.pop(old).close()
        s = BenchSettings()
        det = make_detector("chronofuse", s.horizon_us, Path(ckpt), s.device, (s.width, s.height))
        if mode == "t_k":
            det = EgoReprojectDetector(det, "cutoff")
        _ENV[key] = InterceptEnv(scene=load_scene(s.scene), speed=float(speed), width=s.width, height=s.height,
                                 detector=GatedDetector(det), render_events=True, time_limit_s=s.duration_s)
    return _ENV[key]


def run_episode(mode: str, ckpt: str, speed: float, seed: int) -> dict:
    """One episode (`reset(seed=seed)`) with the checkpoint's boxes read in `mode`'s camera (module docstring)."""
    from simbench.envs.episode import BenchSettings, make_pursuer

    horizon = BenchSettings().horizon_us
    env = _env(mode, ckpt, speed)
    pn = make_pursuer("chronofuse")
    obs, info = env.reset(seed=int(seed))
    pn.reset(info)
    prev, moves, err_claim, err_seen = None, [], [], []
    while True:
        obs, _, term, trunc, info = env.step(pn.act(obs))
        t = int(obs["t_us"][0])
        g = env.ground_truth(t)
        small = g.size and max(g["w"][0], g["h"][0]) < 150          # whole-image boxes at contact: no centre
        c = _centre(g) if small else None
        if c is not None and prev is not None:
            moves.append(float(np.linalg.norm(c - prev)))
        prev = c
        g0 = env.ground_truth(t - horizon) if t >= horizon else g[:0]
        if int(obs["det_count"]) and c is not None and g0.size and max(g0["w"][0], g0["h"][0]) < 150:
            b = obs["det_boxes"][0]
            cb = np.array([b[0] + b[2] / 2, b[1] + b[3] / 2], np.float64)
            err_claim.append(float(np.linalg.norm(cb - c)))
            err_seen.append(float(np.linalg.norm(cb - _centre(g0))))
        if term or trunc:
            break
    return {"seed": int(seed), "capture": bool(info["capture"]), "crash": bool(info["crash"]),
            "min_range_m": float(info["min_range_m"]), "steps_with_box": len(err_claim),
            "gt_motion_px_per_step": _median(moves), "box_vs_gt_at_tk_plus_delta_px": _median(err_claim),
            "box_vs_gt_at_tk_px": _median(err_seen)}


def summary(eps: list[dict]) -> dict:
    from simbench.envs.bench_report import wilson_interval

    def med(key):
        return _median([e[key] for e in eps if e[key] is not None])
    k = sum(e["capture"] for e in eps)
    return {"episodes": len(eps), "captures": k, "capture_ci95": list(wilson_interval(k, len(eps))),
            "crashes": sum(e["crash"] for e in eps),
            **{key: med(key) for key in ("gt_motion_px_per_step", "box_vs_gt_at_tk_plus_delta_px",
                                         "box_vs_gt_at_tk_px")}}


def compare(eps: list[dict], bench: dict, agent: str, speed: float) -> dict | None:
    """Paired capture-rate difference of `eps` against `agent`'s episodes of the benchmark record `bench` at
    `speed` over the same seeds (None when the record lacks them)."""
    from simbench.envs.bench_report import paired_difference

    recs = {int(e["seed"]): e for e in bench["episodes"].get(f"{agent}@{float(speed):g}x", [])}
    if not all(int(e["seed"]) in recs for e in eps):
        return None
    ref = np.array([recs[int(e["seed"])]["capture"] for e in eps], bool)
    return paired_difference(np.array([e["capture"] for e in eps], bool), ref)


def _load(out: Path) -> tuple[dict, float, dict]:
    rec = json.loads((out / "frame.json").read_text())
    eps = rec["episodes"]
    if set(eps) <= set(MODES):               # a record of one speed keyed by mode
        eps = {f"{m}@{float(rec['speed']):g}x": v for m, v in eps.items()}
    return eps, float(rec["wall_s"]), rec


def main(argv: list[str] | None = None) -> int:
    from simbench.envs.parallel import run_parallel

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ckpt", type=Path, default=Path("results/intercept-detectors/checkpoints/chronofuse.pt"))
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0])
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    ap.add_argument("--seeds", type=int, nargs=2, default=[100, 110], metavar=("FIRST", "END"),
                    help="episode seeds FIRST..END-1 (default 100 110; the benchmark's are 0..49)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--compare", type=Path, default=None, metavar="RESULTS_JSON")
    ap.add_argument("--compare-agent", nargs="+", default=["rvt"], metavar="AGENT")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--report-only", action="store_true", help="rewrite frame.md from OUT/frame.json; run nothing")
    a = ap.parse_args(argv)
    if not a.ckpt.is_file():
        print(f"intercept_frame: no checkpoint {a.ckpt}", file=sys.stderr)
        return 2
    if a.seeds[1] <= a.seeds[0] or a.workers < 1 or min(a.speeds) <= 0:
        print("intercept_frame: need FIRST < END, --workers >= 1 and positive speeds", file=sys.stderr)
        return 2
    bench = None
    if a.compare is not None:
        from simbench.envs.episode import BenchSettings

        bench, st = json.loads(a.compare.read_text()), BenchSettings()
        cfg = bench["config"]
        if (cfg["width"], cfg["height"], cfg["horizon_us"], float(cfg["time_limit_s"]), cfg["scene"],
                cfg.get("hfov_deg")) != (st.width, st.height, st.horizon_us, st.duration_s, st.scene, st.hfov_deg):
            print(f"intercept_frame: {a.compare} ran other settings than the probe's ({st})", file=sys.stderr)
            return 2
    seeds = list(range(*a.seeds))
    keys = [(m, float(k)) for m in a.modes for k in a.speeds]
    cmd = " ".join([".venv/bin/python benchmarks/intercept_frame.py", *(argv if argv is not None else sys.argv[1:])])
    if a.report_only:
        eps, wall, rec = _load(a.out)
        cmd = rec.get("command", cmd.replace(" --report-only", ""))      # the call that ran the episodes
    else:
        t0 = time.perf_counter()
        tasks = [(m, str(a.ckpt), k, s) for m, k in keys for s in seeds]
        flat = run_parallel(run_episode, tasks, a.workers, "intercept_frame episodes")
        eps = {f"{m}@{k:g}x": flat[i * len(seeds):(i + 1) * len(seeds)] for i, (m, k) in enumerate(keys)}
        wall = time.perf_counter() - t0
    rows = []
    for m, k in keys:
        e = eps[f"{m}@{k:g}x"]
        rows.append({"mode": m, "speed": k, **summary(e),
                     "paired": None if bench is None else {g: compare(e, bench, g, k) for g in a.compare_agent}})
    lines = ["# Which camera frame do ChronoFuse's closed-loop boxes follow?", "",
             f"Command: `{cmd}` ({wall / 60:.1f} min). The checkpoint `{a.ckpt.name}` behind the benchmark's track "
             f"gate, with its env and settings, on episode seeds {seeds[0]}–{seeds[-1]}; only the camera pose its "
             "boxes are read in differs (the script's docstring).", "",
             "| boxes read in the camera of | speed | captures [Wilson 95 %] | crashes | target motion in the image, "
             "px/step (median) | box − GT at t_k+Δ, px | box − GT at t_k, px |"
             + ("" if bench is None else "".join(f" − benchmark's {g} [95 %] |" for g in a.compare_agent)),
             "|---|---|---|---|---|---|---|" + ("" if bench is None else "---|" * len(a.compare_agent))]
    for r in rows:
        lo, hi = r["capture_ci95"]
        p = r["paired"]
        lines.append(f"| {r['mode']} | {r['speed']:g}× | {r['captures']}/{r['episodes']} [{lo:.2f}, {hi:.2f}] "
                     f"| {r['crashes']} | {_fmt(r['gt_motion_px_per_step'])} "
                     f"| {_fmt(r['box_vs_gt_at_tk_plus_delta_px'])} | {_fmt(r['box_vs_gt_at_tk_px'])} |"
                     + ("" if bench is None else "".join(
                         " – |" if p[g] is None else
                         f" {p[g]['difference']:+.2f} [{p[g]['ci95'][0]:+.2f}, {p[g]['ci95'][1]:+.2f}] |"
                         for g in a.compare_agent)))
    lines += ["", "Box − GT: the median over an episode's steps with a box of the distance between the box centre "
              "the pursuer sees and the ground truth's (at t_k+Δ in the camera of t_k+Δ; at t_k in the camera of "
              "t_k), then the median over episodes. In the t_k+Δ rows that box is the network's own output; in the "
              "t_k rows it is the output re-projected into the camera of t_k+Δ, so their first column is the one to "
              "read (the camera then turns little, and the two columns nearly agree)."]
    if bench is not None:
        lines += ["", "Paired differences: capture rate minus that of the benchmark's "
                  f"{', '.join(f'`{g}`' for g in a.compare_agent)} agent(s) over the same seeds (`{a.compare}`), 95 % "
                  "paired-bootstrap interval."]
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(a.out / "frame.json", {"command": cmd, "ckpt": str(a.ckpt), "seeds": seeds, "rows": rows,
                                              "episodes": eps, "wall_s": wall})
    atomic_write_bytes(a.out / "frame.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
