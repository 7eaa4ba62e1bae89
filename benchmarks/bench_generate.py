"""Generation benchmark: simulated seconds per wall second at 320×240 per speed, and the share of time in each
pipeline stage (render / sampling / events / labels / I/O), from the stage timers `simbench generate` stores in
``meta.json["timings"]``.

    .venv/bin/python benchmarks/bench_generate.py                               # speeds 1 2 3 4, 2 s each
    .venv/bin/python benchmarks/bench_generate.py --speeds 1 4 --duration 1 --json results/bench_generate.json

A tiny warm-up sequence runs first (numba JIT of the DVS kernels, paid once per worker process; its wall time is
reported as ``warmup_s_once_per_process``). Stages: ``setup`` builds the scene and the GL context (once per sequence), ``sampling`` computes the adaptive render
times, ``render`` draws frames (MuJoCo EGL, CPU llvmpipe here), ``events`` is the DVS simulator, ``labels`` the box
computation, ``io`` the HDF5/npy writing. Goal (issue 4): events + labels + I/O add ≤ 30 % to rendering alone
(render + sampling). One sequence per speed runs serially in this process; on a shared machine the numbers are
noisy — the stage *shares* are measured within the same run, so they are more robust than the absolute rates, and
``sim_s_per_cpu_s`` (process CPU time, all threads incl. llvmpipe's) is less sensitive to other load than wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from simbench.generate import make_config, plan_jobs  # noqa: E402
from simbench.generate.pipeline import real_source, write_sequence  # noqa: E402

STAGES = ("setup", "sampling", "render", "events", "labels", "io")


def bench(speeds: list[float], duration_s: float, resolution: str, scene: str, dvs: str, seed: int,
          frames: bool) -> dict:
    cfg = make_config(scene, speeds, 1, duration_s, [1, 0, 0], resolution, seed, dvs=dvs, frames=frames)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        # warm-up (not timed in the rows): numba compiles the DVS kernels once per process (cost reported)
        warm = make_config(scene, [1], 1, 0.05, [1, 0, 0], "64x48", seed, dvs=dvs)
        wjob = plan_jobs(warm)[0]
        (Path(tmp) / "warm").mkdir()
        t0 = time.perf_counter()
        write_sequence(wjob, Path(tmp) / "warm", real_source)
        warmup_s = time.perf_counter() - t0
        for job in plan_jobs(cfg):
            folder = Path(tmp) / job.rel_dir
            folder.mkdir(parents=True)
            t0, c0 = time.perf_counter(), time.process_time()
            meta = write_sequence(job, folder, real_source)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            tm = meta["timings"]
            st = {k: float(tm.get(k, 0.0)) for k in STAGES}
            rend = st["render"] + st["sampling"]
            extra = st["events"] + st["labels"] + st["io"]
            steady = wall - st["setup"]
            size = sum(p.stat().st_size for p in folder.iterdir())
            rows.append({
                "speed": job.speed, "duration_s": duration_s, "wall_s": round(wall, 3),
                "sim_s_per_wall_s": round(duration_s / wall, 4),
                "sim_s_per_wall_s_excl_setup": round(duration_s / steady, 4) if steady > 0 else None,
                "cpu_s": round(cpu, 3), "sim_s_per_cpu_s": round(duration_s / cpu, 4) if cpu > 0 else None,
                "stage_s": {k: round(v, 3) for k, v in st.items()},
                "share_excl_setup": {k: round(v / steady, 3) for k, v in st.items() if k != "setup"},
                "overhead_vs_render": round(extra / rend, 3) if rend > 0 else None,
                "overhead_events": round(st["events"] / rend, 3) if rend > 0 else None,
                "overhead_labels": round(st["labels"] / rend, 3) if rend > 0 else None,
                "overhead_io": round(st["io"] / rend, 3) if rend > 0 else None,
                "renders": meta["counts"]["renders"], "events": meta["counts"]["events"],
                "boxes": meta["counts"]["boxes"], "bytes": size,
                "bytes_per_sim_s": round(size / duration_s),
            })
            print(json.dumps(rows[-1]), file=sys.stderr)
    return {"config": cfg.to_dict(), "host": {"cpus": os.cpu_count(), "python": platform.python_version(),
                                              "load_avg_1m": os.getloadavg()[0]}, "rows": rows,
            "warmup_s_once_per_process": round(warmup_s, 3),
            "goal": "events + labels + io <= 30% of render + sampling (overhead_vs_render <= 0.30)"}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--speeds", type=float, nargs="+", default=[1, 2, 3, 4])
    p.add_argument("--duration", type=float, default=2.0, help="simulated seconds per speed (default 2)")
    p.add_argument("--resolution", default="320x240")
    p.add_argument("--scene", default="mixed")
    p.add_argument("--dvs", default="realistic")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames", action="store_true")
    p.add_argument("--json", default=None, help="also write the result here")
    a = p.parse_args(argv)
    res = bench(a.speeds, a.duration, a.resolution, a.scene, a.dvs, a.seed, a.frames)
    text = json.dumps(res, indent=2)
    print(text)
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
