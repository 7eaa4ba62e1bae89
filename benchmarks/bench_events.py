#!/usr/bin/env python
"""Throughput of `simbench.events.EventSimulator` on a textured pan (not a test; numbers depend on the machine).

Input: a periodic smoothed-noise texture (Gaussian-blurred white noise, blur σ = --sigma-px px, log-luminance std
--log-std around luminance 0.3) shifted 1 px per frame, one frame every --frame-us µs (default 1 ms), float32
linear luminance (or uint8 with --uint8). The default texture gives roughly the event density of the v2e reference
measurement quoted in issue 2 (562 frames/s and 0.42 Mev/s at 320×240, i.e. ≈ 750 events per frame).

Only `feed` is timed (frame slicing is outside the clock). Reported: frames/s and Mev/s from wall time and from
this process's CPU time (the CPU-time figure is less disturbed by other jobs on a shared machine), and the cost
per pixel per frame (ns), which should be flat across resolutions (cost linear in pixel count).

    .venv/bin/python benchmarks/bench_events.py                       # 320x240 and 1280x720, clean + realistic
    .venv/bin/python benchmarks/bench_events.py --frames 5000 --frames-hd 500 --log-std 0.3 --sigma-px 12
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numba
import numpy as np

from simbench.events import DVSConfig, EventSimulator
from simbench.events.synthetic import TexturedPan


def bench(width: int, height: int, preset: str, frames: int, frame_us: int, sigma_px: float, log_std: float,
          uint8: bool) -> dict[str, float]:
    pan = TexturedPan(height, width, 1, sigma_px=sigma_px, log_std=log_std, seed=0)
    sim = EventSimulator(height, width, DVSConfig.preset(preset), seed=0)

    def frame(k: int) -> np.ndarray:
        f = pan.frame(k)
        return (f * 255 + 0.5).astype(np.uint8) if uint8 else f

    for k in range(5):                                    # warm-up (JIT is cached on disk after the first run)
        sim.feed(frame(k), k * frame_us)
    wall = cpu = 0.0
    n_ev = 0
    for k in range(5, 5 + frames):
        f = frame(k)
        w0, c0 = time.perf_counter(), time.process_time()
        ev = sim.feed(f, k * frame_us)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        n_ev += ev.size
    return {"fps_wall": frames / wall, "mevs_wall": n_ev / wall / 1e6, "fps_cpu": frames / cpu,
            "mevs_cpu": n_ev / cpu / 1e6, "ev_per_frame": n_ev / frames,
            "ns_per_px": cpu / frames / (width * height) * 1e9}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3000, help="timed frames at 320x240 (default 3000)")
    ap.add_argument("--frames-hd", type=int, default=300, help="timed frames at 1280x720 (default 300)")
    ap.add_argument("--frame-us", type=int, default=1000, help="frame interval in µs (default 1000)")
    ap.add_argument("--sigma-px", type=float, default=24.0, help="texture blur σ in px (default 24)")
    ap.add_argument("--log-std", type=float, default=0.18, help="texture log-luminance std (default 0.18)")
    ap.add_argument("--presets", nargs="+", default=["clean", "realistic"], help="DVS presets")
    ap.add_argument("--uint8", action="store_true", help="feed uint8 frames instead of float32")
    args = ap.parse_args(argv)
    if args.frames < 1 or args.frames_hd < 1 or args.frame_us < 1:
        ap.error("--frames, --frames-hd and --frame-us must be >= 1")

    load = os.getloadavg()
    print(f"# bench_events: textured pan 1 px/frame, frame interval {args.frame_us} µs, "
          f"{'uint8' if args.uint8 else 'float32'} input, texture sigma {args.sigma_px} px, log-std {args.log_std}")
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, numpy {np.__version__}, "
          f"numba {numba.__version__}, load average before run {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print("| resolution | preset | frames | events/frame | frames/s (wall) | Mev/s (wall) | frames/s (CPU) "
          "| Mev/s (CPU) | ns/px/frame (CPU) |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for (w, h), n in (((320, 240), args.frames), ((1280, 720), args.frames_hd)):
        for preset in args.presets:
            r = bench(w, h, preset, n, args.frame_us, args.sigma_px, args.log_std, args.uint8)
            print(f"| {w}x{h} | {preset} | {n} | {r['ev_per_frame']:.0f} | {r['fps_wall']:.0f} | "
                  f"{r['mevs_wall']:.2f} | {r['fps_cpu']:.0f} | {r['mevs_cpu']:.2f} | {r['ns_per_px']:.2f} |",
                  flush=True)
    load = os.getloadavg()
    print(f"# load average after run {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
