"""`chronofuse train`: train a streaming detector (rvt / ft-only / chronofuse / chronofuse-nores).

Times are given in ms and converted to integer µs rounding half up. Multi-process:
``torchrun --nproc_per_node N -m chronofuse.cli.train --data ... --out ...`` (torchrun sets WORLD_SIZE/RANK and the
run joins the process group: gloo on CPU, nccl on CUDA); --batch-size is per process.
"""

from __future__ import annotations

import argparse

from chronofuse.cli.options import PERIOD_MS, add_partition_split
from chronofuse.data.config import AugmentConfig, DataConfig
from chronofuse.units import ms_to_us


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("data")
    g.add_argument("--data", metavar="DIR", help="dataset root (required unless --resume)")
    g.add_argument("--format", default="simbench", help="dataset format (chronofuse.datasets; default simbench)")
    g.add_argument("--split", default="train", help="training split folder (default train)")
    g.add_argument("--val-split", default="val", help="validation split, or 'none' (default val)")
    g.add_argument("--speeds", nargs="+", metavar="K", help="include DIR/speed_<K>x/ (default: all speed_*x)")
    g.add_argument("--window-ms", type=str, default=PERIOD_MS, help=f"event window T_win in ms (default {PERIOD_MS})")
    g.add_argument("--stride-ms", type=str, default=PERIOD_MS, help=f"step period in ms (default {PERIOD_MS})")
    g.add_argument("--horizon-ms", type=str, default=PERIOD_MS,
                   help=f"future-target horizon Δ in ms (default {PERIOD_MS})")
    g.add_argument("--label-tolerance-ms", type=str, default=None,
                   help="max |t_label - t_query| in ms (default: half the label period)")
    g.add_argument("--no-augment", action="store_true", help="disable h-flip/zoom augmentation")
    g.add_argument("--cache-mb", type=float, default=512.0, help="histogram cache bound per process (MiB)")
    m = p.add_argument_group("model")
    m.add_argument("--variant", default="chronofuse", choices=["rvt", "ft-only", "chronofuse", "chronofuse-nores"])
    m.add_argument("--size", default="nano", choices=["nano", "tiny", "small", "base"])
    m.add_argument("--init", metavar="CKPT", help="initialise from a checkpoint's matching weights: an rvt run, or "
                                                  "one of RVT's own checkpoints (.ckpt; fusion layers start fresh)")
    add_partition_split(m, default=2)
    m.add_argument("--fusion-init", default="paper", choices=["paper", "gate"],
                   help="fusion module initialisation: paper (BN γ = β = 0) or gate (F + α·R, α = 0; default paper)")
    o = p.add_argument_group("optimisation")
    o.add_argument("--steps", type=int, default=1000, help="optimizer steps (default 1000)")
    o.add_argument("--batch-size", type=int, default=8, help="rows per process per step (default 8)")
    o.add_argument("--seq-len", type=int, default=5, help="L steps per row, truncated BPTT (default 5)")
    o.add_argument("--lr", type=float, default=None, help="peak lr (default 2e-4·sqrt(global batch / 8), RVT)")
    o.add_argument("--weight-decay", type=float, default=0.0)
    o.add_argument("--clip-grad", type=float, default=1.0, help="max gradient norm, 0 = off (default 1.0)")
    o.add_argument("--stream-fraction", type=float, default=0.5, help="streaming share of the batch (default 0.5)")
    o.add_argument("--seed", type=int, default=0)
    o.add_argument("--fusion-lr-mult", type=float, default=1.0, help="lr multiple of the fusion module (default 1)")
    o.add_argument("--fusion-warmup-steps", type=int, default=0,
                   help="first N steps train only the fusion module (default 0)")
    r = p.add_argument_group("run")
    r.add_argument("--out", required=True, metavar="DIR", help="run folder (config.json, log.csv, last.pt, best.pt)")
    r.add_argument("--resume", action="store_true", help="continue OUT/last.pt bit-exactly (its config is used)")
    r.add_argument("--val-every", type=int, default=500, help="validate every N steps (0: only at the end)")
    r.add_argument("--val-batches", type=int, default=None, help="limit validation to N batches")
    r.add_argument("--val-sap-every", type=int, default=0,
                   help="validation sAP every N steps and at the end (val_sAP columns; default 0: none)")
    r.add_argument("--select", default="val_loss", choices=["val_loss", "val_sAP"],
                   help="best.pt keeps the lowest val_loss or the highest val_sAP (default val_loss)")
    r.add_argument("--ckpt-every", type=int, default=500, help="checkpoint every N steps (0: only at the end)")
    r.add_argument("--log-every", type=int, default=10, help="CSV row every N steps")
    r.add_argument("--stop-at", type=int, default=None, help="stop with a checkpoint at this global step")
    r.add_argument("--threads", type=int, default=None, help="torch CPU threads per process")
    r.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    r.add_argument("--no-progress", action="store_true", help="no tqdm bar")


def config_from_args(args: argparse.Namespace):
    from chronofuse.runconfig import TrainConfig
    tol = None if args.label_tolerance_ms is None else ms_to_us(args.label_tolerance_ms)
    data = DataConfig(window_us=ms_to_us(args.window_ms), stride_us=ms_to_us(args.stride_ms),
                      horizon_us=ms_to_us(args.horizon_ms), label_tolerance_us=tol, cache_mb=args.cache_mb,
                      augment=AugmentConfig(enabled=not args.no_augment))
    val_split = None if str(args.val_split).lower() == "none" else args.val_split
    return TrainConfig(data_dir=args.data or "", format=args.format, split=args.split, val_split=val_split,
                       speeds=args.speeds, variant=args.variant, size=args.size,
                       partition_split_32=args.partition_split, data=data, steps=args.steps,
                       batch_size=args.batch_size, seq_len=args.seq_len, lr=args.lr, weight_decay=args.weight_decay,
                       clip_grad=args.clip_grad, stream_fraction=args.stream_fraction, augment=not args.no_augment,
                       val_every=args.val_every, val_batches=args.val_batches, ckpt_every=args.ckpt_every,
                       log_every=args.log_every, seed=args.seed, threads=args.threads, device=args.device,
                       init=args.init, fusion_init=args.fusion_init, fusion_lr_mult=args.fusion_lr_mult,
                       fusion_warmup_steps=args.fusion_warmup_steps, val_sap_every=args.val_sap_every,
                       select=args.select)


def run(args: argparse.Namespace) -> int:
    from chronofuse.train import train
    cfg = config_from_args(args)
    if not args.resume:
        cfg.validate()
    res = train(cfg, args.out, resume=args.resume, stop_at=args.stop_at, progress=not args.no_progress)
    val = "n/a" if res.val_loss is None else f"{res.val_loss:.4f}"
    tr = "n/a" if res.train_loss is None else f"{res.train_loss:.4f}"
    if res.is_main:
        print(f"train: step {res.step}, train loss {tr}, val loss (future targets) {val}, "
              f"checkpoint {res.out / 'last.pt'}")
    return 130 if res.interrupted else 0


def main() -> int:
    """`python -m chronofuse.cli.train ...` (e.g. under torchrun)."""
    from chronofuse.cli import main as cli_main
    import sys
    return cli_main(["train", *sys.argv[1:]])


if __name__ == "__main__":
    raise SystemExit(main())
