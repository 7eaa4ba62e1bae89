"""Model benchmark: parameters and streaming inference latency (ms per step) of chronofuse.models.

    .venv/bin/python benchmarks/bench_model.py                      # nano + tiny, 320x240, 2 threads
    .venv/bin/python benchmarks/bench_model.py --sizes nano --steps 200 --json results/bench_model.json

One step = one `model(x_k, state)` call on a (1, 20, H, W) stacked histogram (H, W padded inside the model to a
multiple of 64: 240x320 -> 256x320), recurrent state carried, eval mode, `torch.inference_mode()`. Variants are
timed in interleaved rounds (rvt, chronofuse, rvt, ...) so that load from other processes on a shared machine hits
both alike; the overhead is the ratio of their mean step times. Goal for the CPU preset: mean step < 33.333 ms
(the horizon), i.e. real time at the 30 Hz step grid.

Other benchmarks (e.g. training samples/s) can add a function `bench_<name>(args) -> dict` and register it in
`SECTIONS`; `main` runs the sections chosen with --sections and merges their results into one JSON.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from typing import Callable

import torch

from chronofuse.models import build_model, count_parameters
from chronofuse.units import DEFAULT_PERIOD_US

HORIZON_MS = DEFAULT_PERIOD_US / 1000


def make_input(height: int, width: int, seed: int = 0, density: float = 0.05) -> torch.Tensor:
    """A (1, 20, H, W) float stacked histogram: a fraction `density` of pixels carry 1..10 counts."""
    g = torch.Generator().manual_seed(seed)
    counts = torch.randint(1, 11, (1, 20, height, width), generator=g).float()
    mask = torch.rand(1, 1, height, width, generator=g) < density
    return counts * mask


def time_steps(model: torch.nn.Module, x: torch.Tensor, steps: int, state=None) -> tuple[list[float], object]:
    """Wall-clock ms of `steps` consecutive recurrent steps (state carried); returns (times, last state)."""
    times = []
    with torch.inference_mode():
        for _ in range(steps):
            t0 = time.perf_counter()
            _, state = model(x, state)
            if x.is_cuda:
                torch.cuda.synchronize()
            times.append((time.perf_counter() - t0) * 1e3)
    return times, state


def bench_inference(args: argparse.Namespace) -> dict:
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    x = make_input(args.height, args.width).to(device)
    res: dict = {}
    for size in args.sizes:
        models = {}
        for v in args.variants:
            torch.manual_seed(0)
            models[v] = build_model(size, v, num_classes=args.num_classes).eval().to(device)
        times: dict[str, list[float]] = {v: [] for v in models}
        states = {v: None for v in models}
        for v, m in models.items():                       # warm-up (allocator, kernels)
            _, states[v] = time_steps(m, x, args.warmup)
        per_round = max(1, args.steps // args.rounds)
        for _ in range(args.rounds):
            for v, m in models.items():
                t, states[v] = time_steps(m, x, per_round, states[v])
                times[v] += t
        entry = {}
        for v, m in models.items():
            t = times[v]
            entry[v] = {"params": count_parameters(m), "mean_ms": statistics.fmean(t),
                        "median_ms": statistics.median(t), "p90_ms": sorted(t)[int(0.9 * (len(t) - 1))],
                        "steps": len(t), "realtime": statistics.fmean(t) < HORIZON_MS}
        if "rvt" in entry and "chronofuse" in entry:
            r, c = entry["rvt"], entry["chronofuse"]
            entry["chronofuse_overhead"] = {
                "params_pct": 100.0 * (c["params"] - r["params"]) / r["params"],
                "latency_mean_pct": 100.0 * (c["mean_ms"] - r["mean_ms"]) / r["mean_ms"],
                "latency_median_pct": 100.0 * (c["median_ms"] - r["median_ms"]) / r["median_ms"]}
        res[size] = entry
    return {"inference": {"height": args.height, "width": args.width, "threads": args.threads,
                          "device": str(device), "sizes": res}}


#: name -> function(args) -> dict; extend with further sections (e.g. training throughput)
SECTIONS: dict[str, Callable[[argparse.Namespace], dict]] = {"inference": bench_inference}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sections", nargs="+", default=["inference"], choices=sorted(SECTIONS))
    p.add_argument("--sizes", nargs="+", default=["nano", "tiny"], choices=["nano", "tiny", "small", "base"])
    p.add_argument("--variants", nargs="+", default=["rvt", "chronofuse"])
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--num-classes", type=int, default=3)
    p.add_argument("--steps", type=int, default=100, help="timed steps per variant")
    p.add_argument("--rounds", type=int, default=10, help="interleaved rounds the steps are split into")
    p.add_argument("--warmup", type=int, default=10)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None, help="also write the results here")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    out = {"torch": torch.__version__, "python": platform.python_version(), "machine": platform.machine(),
           "cpu_count": os.cpu_count(), "load_avg_before": os.getloadavg()}
    for name in args.sections:
        out.update(SECTIONS[name](args))
    out["load_avg_after"] = os.getloadavg()
    if "inference" in out:
        inf = out["inference"]
        print(f"inference {inf['width']}x{inf['height']} (padded to x64), {inf['threads']} threads, {inf['device']}")
        print(f"{'size':6} {'variant':18} {'params':>10} {'mean ms':>8} {'median':>8} {'p90':>8}  < {HORIZON_MS} ms")
        for size, entry in inf["sizes"].items():
            for v, r in entry.items():
                if v == "chronofuse_overhead":
                    continue
                print(f"{size:6} {v:18} {r['params']:>10,} {r['mean_ms']:>8.2f} {r['median_ms']:>8.2f} "
                      f"{r['p90_ms']:>8.2f}  {'yes' if r['realtime'] else 'NO'}")
            if "chronofuse_overhead" in entry:
                o = entry["chronofuse_overhead"]
                print(f"{size:6} chronofuse overhead: params +{o['params_pct']:.2f}%, latency mean "
                      f"{o['latency_mean_pct']:+.2f}% (median {o['latency_median_pct']:+.2f}%)   "
                      f"[paper: +0.93% params, +2.84% latency]")
    print(f"load average before/after: {out['load_avg_before']} / {out['load_avg_after']} "
          f"(shared machine: timings are noisy)")
    if args.json:
        from chronofuse.fileio import atomic_write_json
        atomic_write_json(args.json, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
