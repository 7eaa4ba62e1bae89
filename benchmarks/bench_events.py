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

A second table, "rendered-like frames", feeds `MovingDisc` frames (static low-contrast background, one textured
disc of radius 30 px moving 0.4 px/ms) at 320×240 with an adaptive-looking frame step: --rendered-frame-us
(default 7500 µs) times a factor drawn uniformly in [1 − --rendered-jitter, 1 + --rendered-jitter] per frame
(seeded), as `simbench generate` does with its adaptive step. This is the case where the photoreceptor low-pass
used to cost a least-squares polynomial fit per frame (several ms); report it with CPU time.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numba
import numpy as np

from simbench.events import DVSConfig, EventSimulator
from simbench.events.synthetic import MovingDisc, TexturedPan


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


def bench_rendered(preset: str, frames: int, frame_us: int, jitter: float,
                   width: int = 320, height: int = 240) -> dict[str, float]:
    """CPU ms per `feed` of `MovingDisc` frames with a jittered frame step (frame synthesis outside the clock)."""
    scene = MovingDisc(height, width, seed=0)
    sim = EventSimulator(height, width, DVSConfig.preset(preset), seed=0)
    rng = np.random.default_rng(0)
    t = 0
    cpu = wall = 0.0
    n_ev = 0
    for k in range(5 + frames):
        f = scene.frame(t)
        w0, c0 = time.perf_counter(), time.process_time()
        ev = sim.feed(f, t)
        if k >= 5:                                        # first 5 frames: warm-up
            wall += time.perf_counter() - w0
            cpu += time.process_time() - c0
            n_ev += ev.size
        t += max(1, int(round(frame_us * rng.uniform(1.0 - jitter, 1.0 + jitter))))
    return {"ms_cpu": cpu / frames * 1e3, "ms_wall": wall / frames * 1e3, "ev_per_frame": n_ev / frames}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3000, help="timed frames at 320x240 (default 3000)")
    ap.add_argument("--frames-hd", type=int, default=300, help="timed frames at 1280x720 (default 300)")
    ap.add_argument("--frame-us", type=int, default=1000, help="frame interval in µs (default 1000)")
    ap.add_argument("--sigma-px", type=float, default=24.0, help="texture blur σ in px (default 24)")
    ap.add_argument("--log-std", type=float, default=0.18, help="texture log-luminance std (default 0.18)")
    ap.add_argument("--presets", nargs="+", default=["clean", "realistic"], help="DVS presets")
    ap.add_argument("--uint8", action="store_true", help="feed uint8 frames instead of float32")
    ap.add_argument("--rendered-frames", type=int, default=300,
                    help="timed frames of the rendered-like case (default 300; 0 = skip it)")
    ap.add_argument("--rendered-frame-us", type=int, default=7500,
                    help="mean frame step of the rendered-like case in µs (default 7500)")
    ap.add_argument("--rendered-jitter", type=float, default=0.1,
                    help="relative jitter of that step, uniform ± (default 0.1; 0 = constant step)")
    ap.add_argument("--skip-pan", action="store_true", help="only the rendered-like case")
    args = ap.parse_args(argv)
    if args.frames < 1 or args.frames_hd < 1 or args.frame_us < 1:
        ap.error("--frames, --frames-hd and --frame-us must be >= 1")
    if args.rendered_frames < 0 or args.rendered_frame_us < 2 or not 0.0 <= args.rendered_jitter < 1.0:
        ap.error("--rendered-frames must be >= 0, --rendered-frame-us >= 2, --rendered-jitter in [0, 1)")

    load = os.getloadavg()
    print(f"# bench_events: textured pan 1 px/frame, frame interval {args.frame_us} µs, "
          f"{'uint8' if args.uint8 else 'float32'} input, texture sigma {args.sigma_px} px, log-std {args.log_std}")
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, numpy {np.__version__}, "
          f"numba {numba.__version__}, load average before run {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    if not args.skip_pan:
        print("| resolution | preset | frames | events/frame | frames/s (wall) | Mev/s (wall) | frames/s (CPU) "
              "| Mev/s (CPU) | ns/px/frame (CPU) |")
        print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
        for (w, h), n in (((320, 240), args.frames), ((1280, 720), args.frames_hd)):
            for preset in args.presets:
                r = bench(w, h, preset, n, args.frame_us, args.sigma_px, args.log_std, args.uint8)
                print(f"| {w}x{h} | {preset} | {n} | {r['ev_per_frame']:.0f} | {r['fps_wall']:.0f} | "
                      f"{r['mevs_wall']:.2f} | {r['fps_cpu']:.0f} | {r['mevs_cpu']:.2f} | {r['ns_per_px']:.2f} |",
                      flush=True)
    if args.rendered_frames:
        print(f"\n# rendered-like frames (MovingDisc) 320x240, frame step {args.rendered_frame_us} µs "
              f"± {100 * args.rendered_jitter:.0f} % (uniform, per frame)")
        print("| case | preset | frames | events/frame | ms/frame (CPU) | ms/frame (wall) |")
        print("|---|---|---:|---:|---:|---:|")
        for preset in args.presets:
            r = bench_rendered(preset, args.rendered_frames, args.rendered_frame_us, args.rendered_jitter)
            print(f"| rendered-like, {args.rendered_frame_us / 1000:g} ms step | {preset} | {args.rendered_frames} "
                  f"| {r['ev_per_frame']:.0f} | {r['ms_cpu']:.3f} | {r['ms_wall']:.3f} |", flush=True)
    load = os.getloadavg()
    print(f"# load average after run {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
