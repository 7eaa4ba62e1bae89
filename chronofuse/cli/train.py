"""`chronofuse train`: train a streaming detector (rvt / ft-only / chronofuse / chronofuse-nores).

Times are given in ms and converted to integer µs rounding half up. Multi-process:
``torchrun --nproc_per_node N -m chronofuse.cli.train --data ... --out ...`` (torchrun sets WORLD_SIZE/RANK and the
run joins the process group: gloo on CPU, nccl on CUDA); --batch-size is per process.
"""

from __future__ import annotations

import argparse

from chronofuse.cli.options import PERIOD_MS, add_partition_split, size_hw
from chronofuse.data.config import AugmentConfig, DataConfig
from chronofuse.runconfig import RVT_BASE_BATCH, RVT_BASE_LR, SELECT_METRICS, TrainConfig
from chronofuse.units import ms_to_us

#: the defaults every flag shows and uses
_T = TrainConfig()


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("data")
    g.add_argument("--data", metavar="DIR", help="dataset root (required unless --resume)")
    g.add_argument("--format", default=_T.format, help=f"dataset format (chronofuse.datasets; default {_T.format})")
    g.add_argument("--split", default=_T.split, help=f"training split folder (default {_T.split})")
    g.add_argument("--val-split", default=_T.val_split, help=f"validation split, or 'none' (default {_T.val_split})")
    g.add_argument("--speeds", nargs="+", metavar="K", help="include DIR/speed_<K>x/ (default: all speed_*x)")
    g.add_argument("--window-ms", type=str, default=PERIOD_MS, help=f"event window T_win in ms (default {PERIOD_MS})")
    g.add_argument("--stride-ms", type=str, default=PERIOD_MS, help=f"step period in ms (default {PERIOD_MS})")
    g.add_argument("--horizon-ms", type=str, default=PERIOD_MS,
                   help=f"future-target horizon Δ in ms (default {PERIOD_MS})")
    g.add_argument("--label-tolerance-ms", type=str, default=None,
                   help="max |t_label - t_query| in ms (default: half the label period)")
    g.add_argument("--future-labels", metavar="NAME", default=None,
                   help="future targets from this file in each sequence folder instead of its labels ({horizon_us} "
                        "is replaced by Δ in µs; e.g. future_labels_{horizon_us}.npy, the ego-stabilised targets "
                        "simbench intercept-rollouts writes); default: the labels")
    g.add_argument("--no-augment", action="store_true", help="disable h-flip/zoom augmentation")
    g.add_argument("--train-crop", metavar="WxH", default=None,
                   help="train on WxH px crops of the frames, one random position per clip and per streamed sequence, "
                        "cut after the augmentation (validation and inference: whole frames); W and H must be "
                        "multiples of the model's input size multiple (32 x --partition-split, 64 by default; with "
                        "--partition-size PWxPH: 32 x lcm(PW, PH)). "
                        "Default: whole frames")
    g.add_argument("--cache-mb", type=float, default=_T.data.cache_mb,
                   help=f"histogram cache bound per process (MiB, default {_T.data.cache_mb:g})")
    m = p.add_argument_group("model")
    m.add_argument("--variant", default=_T.variant, choices=["rvt", "ft-only", "chronofuse", "chronofuse-nores"])
    m.add_argument("--size", default=_T.size, choices=["nano", "tiny", "small", "base"])
    m.add_argument("--init", metavar="CKPT", help="initialise from a checkpoint's matching weights: an rvt run, or "
                                                  "one of RVT's own checkpoints (.ckpt; fusion layers start fresh)")
    add_partition_split(m, default=_T.partition_split_32)
    m.add_argument("--partition-size", metavar="WxH", default=None,
                   help="fix RVT's window / grid attention partition to WxH feature cells in every stage (e.g. 2x2), "
                        "so a model trained on --train-crop crops attends over the same partitions on whole frames; "
                        "inputs are then padded to multiples of 32 x lcm(W, H) px. Default: RVT's rule (the padded "
                        "input / (32 x --partition-split) per side)")
    m.add_argument("--fpn-stages", type=int, nargs=3, default=list(_T.fpn_in_stages), metavar="S",
                   help="encoder stages the PAFPN reads, one detection level each: 2 3 4 (RVT's, levels at strides "
                        "8/16/32 px; default) or 1 2 3 (levels at 4/8/16 px, a finer head for small objects; stage 4 "
                        "is not built). Stored in the checkpoint")
    m.add_argument("--fusion-init", default=_T.fusion_init, choices=["paper", "gate"],
                   help="fusion module initialisation: paper (BN γ = β = 0) or gate (F + α·R, α = 0; default paper)")
    o = p.add_argument_group("optimisation")
    o.add_argument("--steps", type=int, default=_T.steps, help=f"optimizer steps (default {_T.steps})")
    o.add_argument("--batch-size", type=int, default=_T.batch_size,
                   help=f"rows per process per step (default {_T.batch_size})")
    o.add_argument("--seq-len", type=int, default=_T.seq_len,
                   help=f"L steps per row, truncated BPTT (default {_T.seq_len})")
    o.add_argument("--lr", type=float, default=_T.lr,
                   help=f"peak lr (default {RVT_BASE_LR:g}·sqrt(global batch / {RVT_BASE_BATCH}), RVT)")
    o.add_argument("--weight-decay", type=float, default=_T.weight_decay)
    o.add_argument("--clip-grad", type=float, default=_T.clip_grad,
                   help=f"max gradient norm, 0 = off (default {_T.clip_grad})")
    o.add_argument("--stream-fraction", type=float, default=_T.stream_fraction,
                   help=f"streaming share of the batch (default {_T.stream_fraction})")
    o.add_argument("--seed", type=int, default=_T.seed)
    o.add_argument("--fusion-lr-mult", type=float, default=_T.fusion_lr_mult,
                   help=f"lr multiple of the fusion module (default {_T.fusion_lr_mult:g})")
    o.add_argument("--fusion-warmup-steps", type=int, default=_T.fusion_warmup_steps,
                   help=f"first N steps train only the fusion module (default {_T.fusion_warmup_steps})")
    r = p.add_argument_group("run")
    r.add_argument("--out", required=True, metavar="DIR", help="run folder (config.json, log.csv, last.pt, best.pt)")
    r.add_argument("--resume", action="store_true", help="continue OUT/last.pt bit-exactly (its config is used)")
    r.add_argument("--val-every", type=int, default=_T.val_every,
                   help=f"validate every N steps (0: only at the end; default {_T.val_every})")
    r.add_argument("--val-batches", type=int, default=_T.val_batches, help="limit validation to N batches")
    r.add_argument("--val-sap-every", type=int, default=_T.val_sap_every,
                   help=f"validation sAP every N steps and at the end (val_sAP columns; 0: none; default "
                        f"{_T.val_sap_every})")
    r.add_argument("--select", default=_T.select, choices=list(SELECT_METRICS),
                   help=f"best.pt keeps the lowest val_loss or the highest val_sAP (default {_T.select})")
    r.add_argument("--ckpt-every", type=int, default=_T.ckpt_every,
                   help=f"checkpoint every N steps (0: only at the end; default {_T.ckpt_every})")
    r.add_argument("--log-every", type=int, default=_T.log_every,
                   help=f"CSV row every N steps (default {_T.log_every})")
    r.add_argument("--stop-at", type=int, default=None, help="stop with a checkpoint at this global step")
    r.add_argument("--threads", type=int, default=_T.threads, help="torch CPU threads per process")
    r.add_argument("--device", default=_T.device, choices=["auto", "cpu", "cuda"])
    r.add_argument("--no-progress", action="store_true", help="no tqdm bar")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    tol = None if args.label_tolerance_ms is None else ms_to_us(args.label_tolerance_ms)
    data = DataConfig(window_us=ms_to_us(args.window_ms), stride_us=ms_to_us(args.stride_ms),
                      horizon_us=ms_to_us(args.horizon_ms), label_tolerance_us=tol, cache_mb=args.cache_mb,
                      augment=AugmentConfig(enabled=not args.no_augment), future_labels=args.future_labels)
    val_split = None if str(args.val_split).lower() == "none" else args.val_split
    crop = None if args.train_crop is None else size_hw(args.train_crop, "--train-crop")
    part = None if args.partition_size is None else size_hw(args.partition_size, "--partition-size")
    return TrainConfig(data_dir=args.data or "", format=args.format, split=args.split, val_split=val_split,
                       speeds=args.speeds, variant=args.variant, size=args.size,
                       partition_split_32=args.partition_split, data=data, steps=args.steps,
                       batch_size=args.batch_size, seq_len=args.seq_len, lr=args.lr, weight_decay=args.weight_decay,
                       clip_grad=args.clip_grad, stream_fraction=args.stream_fraction, augment=not args.no_augment,
                       train_crop=crop, partition_size=part, fpn_in_stages=tuple(args.fpn_stages),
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
    import sys

    from chronofuse.cli import main as cli_main
    return cli_main(["train", *sys.argv[1:]])


if __name__ == "__main__":
    raise SystemExit(main())
