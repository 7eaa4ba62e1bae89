#!/usr/bin/env python
"""Rendering throughput and adaptive-sampling savings of `simbench.sequence.SequenceSource` (not a test).

1. frames/s of `render(t)` (RGB -> linear luminance) at 320x240 and 640x480 for every built-in scene, frames at
   evenly spaced times; wall time and this process's CPU time (CPU time is less disturbed by other jobs on a
   shared machine). Label cost (2 segmentation renders + geometry) per label time is reported at 320x240.
2. frames rendered per simulated second with adaptive sampling (lambda = 1 px) vs the fixed rate that guarantees
   the same bound (one frame per smallest adaptive step: a fixed step must not exceed the smallest admissible
   step), at speeds 1 and 4; and the sampler's own cost (ms per sample, no rendering).

    .venv/bin/python benchmarks/bench_render.py                       # all scenes, 20 frames, 2 s simulated
    .venv/bin/python benchmarks/bench_render.py --scenes drones --frames 50 --duration 5 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from simbench.scenes import list_scenes  # noqa: E402
from simbench.sequence import SequenceSource  # noqa: E402


def bench_fps(scene: str, w: int, h: int, frames: int, seed: int) -> dict:
    with SequenceSource(scene, seed=seed, width=w, height=h, duration_us=2_000_000) as src:
        src.render(0)  # warm-up (GL context, textures)
        ts = np.linspace(0, 1_999_999, frames).astype(np.int64)
        w0, c0 = time.perf_counter(), time.process_time()
        for t in ts:
            src.render(int(t))
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        out = {"fps_wall": frames / wall, "fps_cpu": frames / max(cpu, 1e-9)}
        if w == 320:
            w0 = time.perf_counter()
            for t in ts[: max(1, frames // 2)]:
                src.labels(int(t))
            out["label_ms"] = (time.perf_counter() - w0) / max(1, frames // 2) * 1e3
    return out


def bench_sampling(scene: str, speed: float, duration_s: float, seed: int, lam: float) -> dict:
    with SequenceSource(scene, seed=seed, speed=speed, width=320, height=240,
                        duration_us=int(duration_s * 1e6)) as src:
        w0 = time.perf_counter()
        ts = np.fromiter(src.sample_times(lambda_px=lam), dtype=np.int64)
        wall = time.perf_counter() - w0
        st = src.sampling_stats
    dts = np.diff(ts)
    return {"adaptive_per_s": (len(ts) - 1) / duration_s, "fixed_per_s": 1e6 / dts.min(),
            "saving_x": (1e6 / dts.min()) / ((len(ts) - 1) / duration_s), "sampler_ms": wall / len(ts) * 1e3,
            "forced_by_max_hz": st["forced_by_max_hz"], "median_dt_us": float(np.median(dts))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", default=None, help="scenes (default: all built-in)")
    ap.add_argument("--frames", type=int, default=20, help="frames per fps measurement")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds for the sampling comparison")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lambda-px", type=float, default=1.0)
    ap.add_argument("--json", default=None, help="also write the results to this JSON file")
    a = ap.parse_args()
    scenes = a.scenes or list_scenes()
    print(f"# bench_render  host={platform.node()} cpus={os.cpu_count()} load={os.getloadavg()[0]:.1f} "
          f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}  (shared machine: numbers are noisy)")
    res: dict = {"fps": {}, "sampling": {}}
    print(f"{'scene':10s} {'320x240 fps':>12s} {'(cpu)':>7s} {'640x480 fps':>12s} {'(cpu)':>7s} {'label ms':>9s}")
    for s in scenes:
        r1 = bench_fps(s, 320, 240, a.frames, a.seed)
        r2 = bench_fps(s, 640, 480, a.frames, a.seed)
        res["fps"][s] = {"320x240": r1, "640x480": r2}
        print(f"{s:10s} {r1['fps_wall']:12.1f} {r1['fps_cpu']:7.1f} {r2['fps_wall']:12.1f} {r2['fps_cpu']:7.1f} "
              f"{r1['label_ms']:9.1f}")
    print(f"\nframes per simulated second at 320x240, lambda = {a.lambda_px} px, {a.duration} s simulated")
    print(f"{'scene':10s} {'k':>3s} {'adaptive/s':>11s} {'fixed/s':>9s} {'saving':>7s} {'sampler ms':>11s} "
          f"{'forced':>6s}")
    for s in scenes:
        for k in (1.0, 4.0):
            r = bench_sampling(s, k, a.duration, a.seed, a.lambda_px)
            res["sampling"][f"{s}@{k:g}x"] = r
            print(f"{s:10s} {k:3g} {r['adaptive_per_s']:11.0f} {r['fixed_per_s']:9.0f} {r['saving_x']:6.1f}x "
                  f"{r['sampler_ms']:11.2f} {r['forced_by_max_hz']:6d}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    main()
