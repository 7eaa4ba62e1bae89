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

3. ``--compare``: the per-frame cost the generator pays, side by side with a git revision (``--baseline-ref REF``,
   exported to a temporary folder with ``git archive``) in one run, each case in its own subprocess (``PYTHONPATH``
   = this checkout or the export), alternating: ms per frame (process CPU time, all threads, and wall) of the
   mixed scene rendered at its adaptive render times (λ = 1 px, as `simbench generate` does at 1×), of a plain
   MuJoCo scene on the same stack (ground plane + 40 boxes, same size), and ms per label query at the label times
   (60 Hz), at 320x240 and at the study's sensor size (192x128):

    .venv/bin/python benchmarks/bench_render.py --compare --baseline-ref main --frames 150
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

import simbench.gl  # noqa: F401  (sets the GL backend, default egl, before anything imports mujoco)
from simbench.scenes import list_scenes
from simbench.sequence import SequenceSource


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


PLAIN_XML = """<mujoco><visual><global offwidth="1280" offheight="720"/><quality offsamples="0"/></visual>
<worldbody><light pos="0 0 5" dir="0 0 -1" castshadow="false"/><geom type="plane" size="20 20 0.1" rgba=".5 .6 .4 1"/>
<camera name="cam" pos="0 0 1.6" xyaxes="0 -1 0 0 0 1" fovy="55"/>{boxes}</worldbody></mujoco>"""


def _plain_xml(n: int = 40) -> str:
    rng = np.random.default_rng(0)
    return PLAIN_XML.format(boxes="".join(
        f'<body pos="{rng.uniform(3, 15):.3f} {rng.uniform(-4, 4):.3f} {rng.uniform(0.3, 3):.3f}"><geom type="box" '
        f'size="0.2 0.2 0.2" rgba="{rng.uniform(0, 1):.2f} {rng.uniform(0, 1):.2f} {rng.uniform(0, 1):.2f} 1"/></body>'
        for _ in range(n)))


def _worker(case: dict) -> dict:
    """One measurement (run in a subprocess by `--compare`): ms per frame or label, CPU and wall."""
    import mujoco
    w, h, n = case["w"], case["h"], case["frames"]
    if case["kind"] == "plain":
        m = mujoco.MjModel.from_xml_string(_plain_xml())
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        r = mujoco.Renderer(m, h, w)
        r.update_scene(d, camera="cam")
        r.render()
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            r.update_scene(d, camera="cam")
            r.render()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        r.close()
        return {"ms_cpu": cpu / n * 1e3, "ms_wall": wall / n * 1e3}
    with SequenceSource(case["scene"], seed=case["seed"], speed=case["speed"], width=w, height=h,
                        duration_us=10_000_000) as src:
        if case["kind"] == "frames":
            ts = list(src.sample_times(lambda_px=1.0))[1:n + 1]
            src.render(0)
            w0, c0 = time.perf_counter(), time.process_time()
            for t in ts:
                src.render(int(t))
        else:
            ts = src.label_times()[1:n + 1]
            src.labels(0)
            w0, c0 = time.perf_counter(), time.process_time()
            for t in ts:
                src.labels(int(t))
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {"ms_cpu": cpu / len(ts) * 1e3, "ms_wall": wall / len(ts) * 1e3}


def compare(frames: int, baseline: str | None, seeds: list[int], reps: int) -> dict:
    import subprocess
    import sys
    from pathlib import Path
    roots = {"current": str(Path(__file__).resolve().parents[1])}
    if baseline:
        roots["baseline"] = baseline
    cases = []
    for w, h in ((320, 240), (192, 128)):
        cases.append(("plain 40 boxes", {"kind": "plain", "w": w, "h": h, "frames": frames}))
        for seed in seeds:
            cases.append((f"mixed seed {seed} frames", {"kind": "frames", "scene": "mixed", "seed": seed, "speed": 1.0,
                                                          "w": w, "h": h, "frames": frames}))
            cases.append((f"mixed seed {seed} labels", {"kind": "labels", "scene": "mixed", "seed": seed,
                                                          "speed": 1.0, "w": w, "h": h,
                                                          "frames": max(10, frames // 3)}))
    out: dict = {}
    for label, case in cases:
        for rep in range(reps):
            for name in (list(roots) if rep % 2 == 0 else list(roots)[::-1]):  # alternate the order
                env = dict(os.environ, PYTHONPATH=roots[name], OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
                r = subprocess.run([sys.executable, __file__, "--worker", json.dumps(case)], env=env,
                                   capture_output=True, text=True, check=True)
                res = json.loads(r.stdout.strip().splitlines()[-1])
                key = f"{case['w']}x{case['h']}|{label}|{name}"
                out.setdefault(key, []).append(res)
    return out


def print_compare(res: dict, seeds: list[int]) -> None:
    def med(key, field):
        v = res.get(key)
        return float(np.median([x[field] for x in v])) if v else float("nan")
    names = sorted({k.split("|")[2] for k in res})
    print("\n| size | case | " + " | ".join(f"{n} ms CPU (wall)" for n in names) +
          (" | baseline / current (CPU) |" if "baseline" in names else " |"))
    print("|---|---|" + "---:|" * len(names) + ("---:|" if "baseline" in names else ""))
    for size in ("320x240", "192x128"):
        labels = sorted({k.split("|")[1] for k in res if k.startswith(size)})
        for lab in labels:
            row = [f"{med(f'{size}|{lab}|{n}', 'ms_cpu'):.2f} ({med(f'{size}|{lab}|{n}', 'ms_wall'):.2f})"
                   for n in names]
            ratio = ""
            if "baseline" in names:
                ratio = f" {med(f'{size}|{lab}|baseline', 'ms_cpu') / med(f'{size}|{lab}|current', 'ms_cpu'):.2f}x |"
            print(f"| {size} | {lab} | " + " | ".join(row) + " |" + ratio)
        for n in names:
            plain = med(f"{size}|plain 40 boxes|{n}", "ms_cpu")
            mixed = np.mean([med(f"{size}|mixed seed {s} frames|{n}", "ms_cpu") for s in seeds])
            print(f"# {size} {n}: mixed frame / plain frame (CPU) = {mixed / plain:.2f}")


def main() -> None:
    import sys
    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        print(json.dumps(_worker(json.loads(sys.argv[2]))))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", default=None, help="scenes (default: all built-in)")
    ap.add_argument("--frames", type=int, default=20, help="frames per fps measurement")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds for the sampling comparison")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lambda-px", type=float, default=1.0)
    ap.add_argument("--json", default=None, help="also write the results to this JSON file")
    ap.add_argument("--compare", action="store_true", help="only the side-by-side per-frame cost table (see above)")
    ap.add_argument("--baseline-ref", default=None, metavar="REF",
                    help="git revision for --compare (exported to a temporary folder with git archive)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="mixed-scene seeds for --compare")
    ap.add_argument("--reps", type=int, default=2, help="repetitions per case for --compare (median)")
    a = ap.parse_args()
    if a.compare:
        print(f"# bench_render --compare  cpus={os.cpu_count()} load={os.getloadavg()[0]:.1f} frames={a.frames} "
              f"baseline={a.baseline_ref}")
        if a.baseline_ref:
            from baseline import exported_ref
            with exported_ref(a.baseline_ref) as (root, commit):
                print(f"# baseline {a.baseline_ref} = {commit[:12]}")
                res = compare(a.frames, str(root), a.seeds, a.reps)
        else:
            res = compare(a.frames, None, a.seeds, a.reps)
        print_compare(res, a.seeds)
        print(f"# load after: {os.getloadavg()[0]:.1f}")
        if a.json:
            with open(a.json, "w") as f:
                json.dump(res, f, indent=2)
        return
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
