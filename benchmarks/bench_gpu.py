#!/usr/bin/env python
"""GPU render path on a machine with an NVIDIA GPU and EGL (not a test; prepared for a device machine).

1. Which EGL devices the generator would use (`simbench.generate.devices.gpu_device_ids`) and the GL renderer
   each path reports.
2. frames/s of `SequenceSource.render` (mixed scene, adaptive render times, λ = 1 px) per resolution, on the GPU
   and on llvmpipe (Mesa's EGL vendor library forced), each in its own subprocess.
3. How far GPU frames are from llvmpipe's: max |Δ| in 8-bit levels and the fraction of pixels that differ.
4. `simbench generate`'s simulated s per wall s (mixed 320x240, study 192x128; speeds 1 and 4; one worker per
   device), GPU vs llvmpipe.

    MUJOCO_GL=egl python benchmarks/bench_gpu.py --out gpu.json             # ≈ 5 min on one GPU

Without an NVIDIA EGL device it says so and measures llvmpipe only.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import simbench.gl  # noqa: F401  (sets the GL backend, default egl, before anything imports mujoco)

MESA_VENDOR = "/usr/share/glvnd/egl_vendor.d/50_mesa.json"
RESOLUTIONS = ("192x128", "320x240", "640x480", "1280x720")


def _env(path: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]), OMP_NUM_THREADS="1")
    if path == "llvmpipe":
        env["SIMBENCH_RENDER_DEVICE"] = "cpu"
        env.pop("MUJOCO_EGL_DEVICE_ID", None)
        if os.path.exists(MESA_VENDOR):
            env["__EGL_VENDOR_LIBRARY_FILENAMES"] = MESA_VENDOR
    return env


def _sub(case: dict, path: str) -> dict:
    r = subprocess.run([sys.executable, __file__, "--worker", json.dumps(case)], env=_env(path), capture_output=True,
                       text=True, timeout=900)
    if r.returncode != 0:
        return {"error": r.stderr.strip().splitlines()[-1:] or ["failed"]}
    return json.loads(r.stdout.strip().splitlines()[-1])


def _worker(case: dict) -> dict:
    import numpy as np
    if case["kind"] == "fps":
        from simbench.sequence import SequenceSource
        w, h = map(int, case["res"].split("x"))
        with SequenceSource("mixed", seed=0, width=w, height=h, duration_us=10_000_000) as src:
            ts = list(src.sample_times(lambda_px=1.0))[1:case["frames"] + 1]
            src.render(0)
            frames = []
            t0 = time.perf_counter()
            for t in ts:
                f = src.render(int(t), rgb=case.get("keep", False))
                if case.get("keep") and len(frames) < 20:
                    frames.append(f.rgb)
            wall = time.perf_counter() - t0
            out = {"fps": len(ts) / wall, "gl_renderer": src.renderer.gl_renderer}
            if frames:
                path = Path(case["keep_dir"]) / f"{case['res']}.npy"
                np.save(path, np.stack(frames))
        return out
    from simbench.generate import generate_dataset, make_config
    res, scene = case["res"], case["scene"]
    cfg = make_config(scene, [case["speed"]], case["sequences"], case["duration"], [1, 0, 0], res, 0)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        generate_dataset(cfg, Path(tmp) / "ds", workers=case["workers"], progress=False)
        wall = time.perf_counter() - t0
    return {"sim_s_per_wall_s": case["sequences"] * case["duration"] / wall, "wall_s": wall}


def main() -> int:
    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        print(json.dumps(_worker(json.loads(sys.argv[2]))))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--duration", type=float, default=2.0, help="simulated s per generated sequence")
    ap.add_argument("--out", default=None, help="write the results to this JSON file")
    a = ap.parse_args()
    from simbench.generate.devices import gpu_device_ids
    ids = gpu_device_ids()
    paths = ["gpu", "llvmpipe"] if ids else ["llvmpipe"]
    res: dict = {"gpu_device_ids": ids, "cpus": os.cpu_count(), "load_start": os.getloadavg()[0], "fps": {},
                 "gpu_vs_llvmpipe": {}, "generate": {}}
    print(f"# bench_gpu: NVIDIA EGL devices {ids or 'none (llvmpipe only)'}; {os.cpu_count()} CPUs; "
          f"load {os.getloadavg()[0]:.2f}", flush=True)
    with tempfile.TemporaryDirectory() as keep:
        for r in RESOLUTIONS:
            for p in paths:
                d = Path(keep) / p
                d.mkdir(exist_ok=True)
                res["fps"][f"{r}|{p}"] = out = _sub({"kind": "fps", "res": r, "frames": a.frames, "keep": True,
                                                     "keep_dir": str(d)}, p)
                print(f"frames/s {r:9s} {p:9s} {out.get('fps', float('nan')):8.1f}  {out.get('gl_renderer')}",
                      flush=True)
            if ids:
                import numpy as np
                g, c = (np.load(Path(keep) / p / f"{r}.npy").astype(np.int16) for p in ("gpu", "llvmpipe"))
                diff = np.abs(g - c).max(axis=-1)
                res["gpu_vs_llvmpipe"][r] = {"max_levels": int(diff.max()), "frac_px_differ": float((diff > 0).mean()),
                                             "frac_px_over_8_levels": float((diff > 8).mean())}
                print(f"gpu vs llvmpipe {r}: {res['gpu_vs_llvmpipe'][r]}", flush=True)
    workers = max(1, len(ids)) if ids else 1
    for scene, r in (("mixed", "320x240"), ("study", "192x128")):
        for k in (1.0, 4.0):
            for p in paths:
                key = f"{scene} {r} {k:g}x|{p}"
                res["generate"][key] = out = _sub({"kind": "generate", "scene": scene, "res": r, "speed": k,
                                                   "sequences": workers, "duration": a.duration,
                                                   "workers": workers}, p)
                print(f"generate {key:28s} {out.get('sim_s_per_wall_s', float('nan')):.3f} sim s / wall s "
                      f"({workers} worker(s))", flush=True)
    res["load_end"] = os.getloadavg()[0]
    if a.out:
        Path(a.out).write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
