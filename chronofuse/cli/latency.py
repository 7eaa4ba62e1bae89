"""`chronofuse latency`: end-to-end latency of a checkpoint (mean / median / P90 / P95 ms per step over ≥ 500 real
steps), split into representation, inference and decoding + NMS (the paper's Table 2 definition)."""

from __future__ import annotations

import argparse
import sys

from chronofuse.cli.options import add_device, add_partition_split, resolve_device


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ckpt", required=True, metavar="CKPT", help="checkpoint of `chronofuse train`")
    p.add_argument("--data", required=True, metavar="DIR", help="dataset root or sequence folder")
    p.add_argument("--format", default="simbench", help="dataset format (default simbench)")
    p.add_argument("--split", default="test", help="split folder (default test; 'none' = no split level)")
    p.add_argument("--speeds", nargs="+", metavar="K", help="only DIR/speed_<K>x/ (default: all)")
    p.add_argument("--steps", type=int, default=500, help="timed steps, at least (default 500)")
    p.add_argument("--warmup", type=int, default=10, help="untimed warm-up steps (default 10)")
    add_device(p)
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    p.add_argument("--conf-threshold", type=float, default=0.1, help="score threshold before NMS (default 0.1)")
    add_partition_split(p, what=" of --ckpt")
    p.add_argument("--out", metavar="FILE.json", help="also write the profile as JSON")


def run(args: argparse.Namespace) -> int:
    import platform

    import torch

    from chronofuse.errors import InputError
    from chronofuse.eval.latency import format_latency, profile_latency
    from chronofuse.eval.runner import load_ground_truth
    from chronofuse.fileio import atomic_write_json
    from chronofuse.inference import load_checkpoint

    if args.steps < 1 or args.warmup < 0:
        raise InputError("--steps must be >= 1 and --warmup >= 0")
    if args.threads is not None:
        if args.threads < 1:
            raise InputError("--threads must be >= 1")
        torch.set_num_threads(args.threads)
    gt = load_ground_truth(args.data, args.format, None if args.split == "none" else args.split, args.speeds)
    args.device = resolve_device(args.device)
    model, cfg = load_checkpoint(args.ckpt, map_location=args.device, partition_split_32=args.partition_split)
    prof = profile_latency(model, gt.sequences, cfg.data, min_steps=args.steps, warmup=args.warmup,
                           device=args.device, conf_threshold=args.conf_threshold)
    dev = torch.cuda.get_device_name(0) if str(args.device).startswith("cuda") else platform.processor() or "cpu"
    prof.update({"ckpt": args.ckpt, "device": str(args.device), "device_name": dev,
                 "threads": torch.get_num_threads(), "size": getattr(cfg, "size", None),
                 "variant": getattr(cfg, "variant", None), "height": gt.sequences[0].height,
                 "partition_split_32": int(model.config.partition_split_32),
                 "width": gt.sequences[0].width})
    print(f"{prof['variant']}/{prof['size']} on {dev} ({prof['threads']} threads), {prof['n_steps']} steps, "
          f"{prof['width']}x{prof['height']}")
    print(format_latency(prof))
    if args.out:
        atomic_write_json(args.out, prof)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0
