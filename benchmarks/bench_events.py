#!/usr/bin/env python
"""Throughput of `simbench.events.EventSimulator` on a textured pan (not a test; numbers depend on the machine).

Input: a periodic smoothed-noise texture (Gaussian-blurred white noise, blur σ = --sigma-px px, log-luminance std
--log-std around luminance 0.3) shifted 1 px per frame, one frame every --frame-us µs (default 1 ms), float32
linear luminance (or uint8 with --uint8). The default texture gives roughly the event density of a v2e reference
measurement (562 frames/s and 0.42 Mev/s at 320×240, i.e. ≈ 750 events per frame).

Only `feed` is timed (frame slicing is outside the clock). Reported: frames/s and Mev/s from wall time and from
this process's CPU time (the CPU-time figure is less disturbed by other jobs on a shared machine), and the cost
per pixel per frame (ns), which should be flat across resolutions (cost linear in pixel count).

    .venv/bin/python benchmarks/bench_events.py                       # 320x240 and 1280x720, clean + realistic
    .venv/bin/python benchmarks/bench_events.py --frames 5000 --frames-hd 500 --log-std 0.3 --sigma-px 12

A second table, "rendered-like frames", feeds `MovingDisc` frames (static low-contrast background, one textured
disc of radius 30 px moving 0.4 px/ms) at 320×240 with an adaptive-looking frame step: --rendered-frame-us
(default 7500 µs) times a factor drawn uniformly in [1 − --rendered-jitter, 1 + --rendered-jitter] per frame
(seeded), as `simbench generate` does with its adaptive step: the photoreceptor low-pass with irregular frame
steps; report it with CPU time.

``--compare [--baseline-ref REF]``: frames/s (process CPU time) of both presets over pans of different event
densities (≈ 0.002 to ≈ 0.05 events per pixel per frame) with the irregular frame steps `simbench generate` feeds
(1 ms ± --jitter, seeded), each case in its own subprocess for this checkout and for REF (a git revision, exported
to a temporary folder with ``git archive``), alternating, median of --reps; plus the memory-bandwidth floor: the
bytes of per-pixel state each preset's vectorised pass reads and writes per frame, divided by this machine's
measured copy bandwidth (numpy copy of arrays of the same size, i.e. from cache as the kernel sees them, and of
256 MB, i.e. from DRAM).

    .venv/bin/python benchmarks/bench_events.py --compare --baseline-ref main --frames 2000

``--profile``: where the time of one `feed` goes at each density of the sweep (wall time around the simulator's
stages: pass 1 = the vectorised pass over every pixel, pass 2 = the per-active-pixel events — two logs, an exp,
the crossing times —, sort = the time-ordered output), ms per frame and ns per event of pass 2:

    .venv/bin/python benchmarks/bench_events.py --profile --presets clean --frames 1000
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


#: (blur σ px, log-std) of the pans of the density sweep (events per pixel per frame ≈ 0.002 ... 0.05 at 1 px/frame)
DENSITIES = ((48.0, 0.1), (24.0, 0.18), (12.0, 0.25), (12.0, 0.3))
#: bytes of per-pixel state the vectorised pass 1 reads + writes per frame, float32 input (see `_kernels`):
#: clean: frame, band lo/hi (read), previous frame (write), flag (write + read back); general (noisy/realistic):
#: frame (twice), log response (write + read), filtered log old/new, reference R (float64), leak slope,
#: thresholds on/off, flag
STATE_BYTES = {"clean": 4 + 8 + 4 + 2, "realistic": 8 + 8 + 8 + 8 + 4 + 8 + 2}


def _worker_events(case: dict) -> dict:
    w, h, n = case["w"], case["h"], case["frames"]
    pan = TexturedPan(h, w, 1, sigma_px=case["sigma"], log_std=case["log_std"], seed=0)
    sim = EventSimulator(h, w, DVSConfig.preset(case["preset"]), seed=0)
    rng = np.random.default_rng(0)
    t, cpu, n_ev = 0, 0.0, 0
    for k in range(40 + n):                               # 40 warm-up frames (events start after ~13)
        f = pan.frame(k)                                  # outside the clock
        c0 = time.process_time()
        ev = sim.feed(f, t)
        if k >= 40:
            cpu += time.process_time() - c0
            n_ev += ev.size
        t += max(1, int(round(1000 * rng.uniform(1 - case["jitter"], 1 + case["jitter"]))))
    return {"fps_cpu": n / cpu, "ev_px_frame": n_ev / n / (w * h), "ns_px": cpu / n / (w * h) * 1e9}


def _bandwidth(nbytes: int, reps: int) -> float:
    """GB/s of a numpy copy (read + write) of float32 arrays of `nbytes` each."""
    a = np.ones(nbytes // 4, np.float32)
    b = np.empty_like(a)
    np.copyto(b, a)
    c0 = time.process_time()
    for _ in range(reps):
        np.copyto(b, a)
    return 2 * nbytes * reps / (time.process_time() - c0) / 1e9


def compare(args) -> None:
    import json
    import subprocess
    import sys
    from pathlib import Path
    roots = {"current": str(Path(__file__).resolve().parents[1])}
    if args.baseline_root:
        roots["baseline"] = args.baseline_root
    w, h = 320, 240
    print(f"# bench_events --compare: 320x240 float32 pans 1 px/frame, frame step 1 ms ± {100 * args.jitter:.0f} %, "
          f"{args.frames} frames, CPU time, median of {args.reps}; load {os.getloadavg()[0]:.2f}")
    names = list(roots)
    print("| preset | σ px / log-std | events/px/frame | " + " | ".join(f"{n} frames/s" for n in names) +
          (" | current / baseline |" if "baseline" in roots else " |") + " ns/px (current) | vs bandwidth |")
    print("|---|---|---:|" + "---:|" * len(names) + ("---:|" if "baseline" in roots else "") + "---:|---:|")
    bw_cache = _bandwidth(w * h * 4, 2000)
    bw_dram = _bandwidth(256 << 20, 10)
    rows = []
    for preset in args.presets:
        for sigma, ls in DENSITIES:
            case = {"w": w, "h": h, "preset": preset, "sigma": sigma, "log_std": ls, "frames": args.frames,
                    "jitter": args.jitter}
            res: dict = {n: [] for n in names}
            for rep in range(args.reps):
                for n in (names if rep % 2 == 0 else names[::-1]):
                    env = dict(os.environ, PYTHONPATH=roots[n])
                    r = subprocess.run([sys.executable, __file__, "--worker", json.dumps(case)], env=env,
                                       capture_output=True, text=True, check=True)
                    res[n].append(json.loads(r.stdout.strip().splitlines()[-1]))
            med = {n: float(np.median([x["fps_cpu"] for x in res[n]])) for n in names}
            dens = float(np.median([x["ev_px_frame"] for x in res["current"]]))
            ns = float(np.median([x["ns_px"] for x in res["current"]]))
            floor_ns = STATE_BYTES.get(preset, STATE_BYTES["realistic"]) / bw_cache  # ns per px at cache bandwidth
            ratio = f" {med['current'] / med['baseline']:.2f}x |" if "baseline" in med else ""
            print(f"| {preset} | {sigma:g} / {ls:g} | {dens:.4f} | " + " | ".join(f"{med[n]:,.0f}" for n in names) +
                  " |" + ratio + f" {ns:.2f} | {floor_ns / ns * 100:.0f} % |", flush=True)
            rows.append((preset, sigma, ls, dens, med))
    print(f"# copy bandwidth (read + write): {bw_cache:.1f} GB/s for {w * h * 4 / 1e6:.2f} MB arrays (cache), "
          f"{bw_dram:.1f} GB/s for 256 MB (DRAM); state bytes per px per frame: "
          + ", ".join(f"{k} {v}" for k, v in STATE_BYTES.items())
          + "; 'vs bandwidth' = (state bytes / cache bandwidth) / measured ns per px")
    print(f"# load after: {os.getloadavg()[0]:.2f}")


def profile(args) -> None:
    """Stage times of `EventSimulator.feed` (pass 1, pass 2, sort, the rest) per density of the sweep."""
    w, h = 320, 240
    print(f"# bench_events --profile: 320x240 float32 pans 1 px/frame, 1 ms ± {100 * args.jitter:.0f} % steps, "
          f"{args.frames} frames; load {os.getloadavg()[0]:.2f}")
    print("| preset | σ px / log-std | events/px/frame | ms/frame | pass 1 | pass 2 | sort | rest | "
          "pass 2 ns/event |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for preset in args.presets:
        for sigma, ls in DENSITIES:
            pan = TexturedPan(h, w, 1, sigma_px=sigma, log_std=ls, seed=0)
            sim = EventSimulator(h, w, DVSConfig.preset(preset), seed=0)
            acc = {"pass1": 0.0, "pass2": 0.0, "sort": 0.0}
            stages = {"pass1": sim._pass1, "pass2": sim._pass2, "sort": sim._sorted_output}

            def timed(name, f, acc=acc):
                def g(*a):
                    c0 = time.perf_counter()
                    r = f(*a)
                    acc[name] += time.perf_counter() - c0
                    return r
                return g
            rng = np.random.default_rng(0)
            t, total, n_ev = 0, 0.0, 0
            for k in range(40 + args.frames):
                f = pan.frame(k)
                if k == 40:
                    for name, fn in stages.items():
                        setattr(sim, f"_{name}" if name != "sort" else "_sorted_output", timed(name, fn))
                c0 = time.perf_counter()
                ev = sim.feed(f, t)
                if k >= 40:
                    total += time.perf_counter() - c0
                    n_ev += ev.size
                t += max(1, int(round(1000 * rng.uniform(1 - args.jitter, 1 + args.jitter))))
            n = args.frames
            rest = total - sum(acc.values())
            print(f"| {preset} | {sigma:g} / {ls:g} | {n_ev / n / (w * h):.4f} | {total / n * 1e3:.3f} | "
                  + " | ".join(f"{v / total * 100:.0f} %" for v in (*acc.values(), rest))
                  + f" | {acc['pass2'] / max(n_ev, 1) * 1e9:.0f} |", flush=True)
    print(f"# load after: {os.getloadavg()[0]:.2f}")


def _parser() -> argparse.ArgumentParser:
    """The benchmark's flags (see the module docstring)."""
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
    ap.add_argument("--compare", action="store_true",
                    help="density sweep side by side with --baseline-ref (see above)")
    ap.add_argument("--baseline-ref", default=None, metavar="REF",
                    help="git revision for --compare (exported to a temporary folder with git archive)")
    ap.add_argument("--profile", action="store_true", help="where a feed's time goes per density (see above)")
    ap.add_argument("--jitter", type=float, default=0.5, help="relative frame-step jitter for --compare")
    ap.add_argument("--reps", type=int, default=3, help="repetitions per case for --compare (median)")
    return ap


def pan_and_rendered_tables(args) -> None:
    """The default run: the textured-pan table at 320x240 and 1280x720, then the rendered-like frames."""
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


def main(argv: list[str] | None = None) -> int:
    import sys
    if argv is None and len(sys.argv) == 3 and sys.argv[1] == "--worker":
        import json
        print(json.dumps(_worker_events(json.loads(sys.argv[2]))))
        return 0
    ap = _parser()
    args = ap.parse_args(argv)
    if args.profile:
        profile(args)
        return 0
    if args.compare:
        args.baseline_root = None
        if args.baseline_ref:
            from baseline import exported_ref
            with exported_ref(args.baseline_ref) as (root, commit):
                print(f"# baseline {args.baseline_ref} = {commit[:12]}")
                args.baseline_root = str(root)
                compare(args)
        else:
            compare(args)
        return 0
    if args.frames < 1 or args.frames_hd < 1 or args.frame_us < 1:
        ap.error("--frames, --frames-hd and --frame-us must be >= 1")
    if args.rendered_frames < 0 or args.rendered_frame_us < 2 or not 0.0 <= args.rendered_jitter < 1.0:
        ap.error("--rendered-frames must be >= 0, --rendered-frame-us >= 2, --rendered-jitter in [0, 1)")
    pan_and_rendered_tables(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
