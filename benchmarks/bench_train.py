"""Training throughput of the ChronoFuse pipeline on CPU (not a test; numbers depend on the machine).

Measures full training iterations — mixed batch (histograms, augmentation, padding) → L recurrent steps → YOLOX
loss → backward → clipped AdamW step — on a synthetic 320×240 toy dataset (chronofuse.data.synthetic), with a fixed
number of torch threads. A "sample" is one input window (one batch row at one step): samples/s = B·L / s per
iteration. Reports the median (and best: least disturbed by other processes) over the timed iterations after
warm-up, and the share of the time spent building batches. ``--crop WxH`` trains on random crops of that size
(`TrainConfig.train_crop`): the frames are still --width × --height, the model sees crops. ``--fpn-stages 234 123``
adds a row per PAFPN input (`ModelConfig.fpn_in_stages`: 234 = RVT's head at strides 8/16/32 px, the default; 123 =
the stride-4 head at 4/8/16 px).

    .venv/bin/python benchmarks/bench_train.py                     # nano + tiny, rvt + chronofuse, B=4, L=5
    .venv/bin/python benchmarks/bench_train.py --sizes nano --iters 5 --json results/bench_train.json
    .venv/bin/python benchmarks/bench_train.py --sizes nano --height 288 --width 384 --crop 192x192
    .venv/bin/python benchmarks/bench_train.py --sizes nano --variants rvt --height 128 --width 192 --batch-size 8 \
        --seq-len 4 --threads 1 --fpn-stages 234 123           # stride-4 head vs default, the study's shape

Numbers on a shared machine are noisy: compare rows measured in the same run (e.g. chronofuse vs rvt).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chronofuse.cli.options import size_hw
from chronofuse.data import DataConfig, MixedBatcher, SequenceSet, open_sequences
from chronofuse.data.synthetic import write_toy_dataset
from chronofuse.models import build_model, count_parameters
from chronofuse.train import batch_loss, run_steps


def bench(size: str, variant: str, seqs: SequenceSet, batch: int, seq_len: int, warmup: int, iters: int,
          crop: tuple[int, int] | None = None, fpn_in_stages: tuple[int, int, int] = (2, 3, 4)) -> dict:
    torch.manual_seed(0)
    model = build_model(size, variant, num_classes=3, fpn_in_stages=fpn_in_stages)
    seqs.cfg.pad_multiple = model.input_size_multiple
    batcher = MixedBatcher(seqs, batch, seq_len, future=model.future_targets, seed=0, crop=crop)
    opt = torch.optim.AdamW(model.parameters(), lr=2e-4)
    dev = torch.device("cpu")
    state, times, data_times = None, [], []
    for i in range(warmup + iters):
        t0 = time.perf_counter()
        b = batcher.next_batch()
        t1 = time.perf_counter()
        out, new_state = run_steps(model, b, state, dev)
        loss, _, _ = batch_loss(model, out, b, model.future_targets, dev)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        state = new_state.detach()
        t2 = time.perf_counter()
        if i >= warmup:
            times.append(t2 - t0)
            data_times.append(t1 - t0)
    med = statistics.median(times)
    return {"size": size, "variant": variant, "fpn_in_stages": list(fpn_in_stages),
            "level_strides_px": list(model.level_strides), "params": count_parameters(model), "batch": batch,
            "seq_len": seq_len,
            "iter_s_median": med, "samples_per_s": batch * seq_len / med, "iter_s_min": min(times),
            "samples_per_s_best": batch * seq_len / min(times),
            "data_share": statistics.median(data_times) / med, "iters": iters,
            "input_hw": list(batcher.crop or (seqs.height, seqs.width))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=["nano", "tiny"])
    ap.add_argument("--variants", nargs="+", default=["rvt", "chronofuse"])
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--batch-size", type=int, default=4)
    ap.add_argument("--seq-len", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--iters", type=int, default=2)
    ap.add_argument("--crop", type=size_hw, default=None, metavar="WxH",
                    help="train on random WxH crops of the frames (default: whole frames)")
    ap.add_argument("--fpn-stages", nargs="+", default=["234"], choices=["234", "123"],
                    help="PAFPN input stages, one row each: 234 (levels at 8/16/32 px, default), 123 (4/8/16 px)")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        root = write_toy_dataset(Path(tmp), splits={"train": 2}, height=args.height, width=args.width,
                                 duration_us=1_000_000, n_objects=3)
        seqs = SequenceSet(open_sequences(root, split="train"), DataConfig())
        rows = []
        for size in args.sizes:
            for variant, stages in ((v, s) for v in args.variants for s in args.fpn_stages):
                r = bench(size, variant, seqs, args.batch_size, args.seq_len, args.warmup, args.iters, args.crop,
                          tuple(int(c) for c in stages))
                rows.append(r)
                levels = "/".join(map(str, r["level_strides_px"]))
                print(f"{size:5s} {variant:17s} levels {levels:7s} params {r['params'] / 1e6:6.3f} M  "
                      f"{r['samples_per_s']:7.2f} samples/s"
                      f" (best {r['samples_per_s_best']:.2f}; {r['iter_s_median']:.3f} s/iter, "
                      f"B={r['batch']} L={r['seq_len']}, input {r['input_hw'][1]}x{r['input_hw'][0]}, "
                      f"data {100 * r['data_share']:.0f}%)", flush=True)
    res = {"benchmark": "train_throughput", "height": args.height, "width": args.width, "threads": args.threads,
           "torch": torch.__version__, "machine": platform.processor() or platform.machine(), "results": rows}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
