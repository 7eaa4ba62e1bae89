"""`chronofuse import-rvt CKPT --size tiny|small|base [--partition-split 1|2] --out OUT.pt`: one of RVT's own
checkpoints (e.g. its released ``rvt-t.ckpt``) as a ChronoFuse checkpoint that `chronofuse eval|latency --ckpt` run
and `chronofuse train --init` fine-tunes (`chronofuse.models.rvt_import`; docs/MODELS.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from chronofuse.cli.options import add_partition_split, ms_arg
from chronofuse.errors import InputError

#: RVT's event representation ``stacked_histogram_dt=50_nbins=10``: 50 ms windows, one per 50 ms
RVT_WINDOW_MS = "50"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("ckpt", metavar="CKPT", help="RVT checkpoint (Lightning .ckpt or a state dict)")
    p.add_argument("--size", required=True, choices=["tiny", "small", "base"], help="RVT's model size (MDL_CFG)")
    add_partition_split(p, default=2, what=" the checkpoint was trained with")
    p.add_argument("--variant", default="rvt", choices=["rvt", "ft-only", "chronofuse", "chronofuse-nores"],
                   help="our variant to build (default rvt; fusion variants get fresh fusion layers)")
    p.add_argument("--window-ms", default=RVT_WINDOW_MS, help="event window of one step, ms (default 50, RVT's dt)")
    p.add_argument("--stride-ms", default=RVT_WINDOW_MS, help="step period, ms (default 50)")
    p.add_argument("--out", required=True, metavar="OUT.pt", help="ChronoFuse checkpoint to write")


def import_rvt_checkpoint(ckpt: str | Path, out: str | Path, size: str, partition_split_32: int = 2,
                          variant: str = "rvt", window_us: int = 50_000, stride_us: int = 50_000,
                          overrides: dict[str, Any] | None = None):
    """Convert RVT checkpoint `ckpt` and write it to `out` in our checkpoint format (``step`` 0, a `TrainConfig` of
    the model and of RVT's windows, ``model_info`` with the full `ModelConfig`, ``source`` = file name and SHA-256).
    `overrides`: further `ModelConfig` fields (see `from_rvt_state_dict`). Returns the model (eval mode)."""
    from chronofuse.checkpoint import save_checkpoint
    from chronofuse.data.config import DataConfig
    from chronofuse.fileio import file_sha256
    from chronofuse.models.rvt_import import from_rvt_state_dict, read_rvt_checkpoint
    from chronofuse.runconfig import TrainConfig

    ckpt = Path(ckpt)
    sd = read_rvt_checkpoint(ckpt)
    try:
        model = from_rvt_state_dict(sd, size, partition_split_32=partition_split_32, variant=variant,
                                    **(overrides or {}))
    except InputError as exc:
        raise InputError(f"{ckpt}: {exc}") from None
    data = DataConfig(window_us=int(window_us), stride_us=int(stride_us), horizon_us=0)
    data.validate()
    cfg = TrainConfig(variant=variant, size=size, num_classes=model.num_classes,
                      partition_split_32=partition_split_32, data=data, steps=0, init=str(ckpt.name))
    save_checkpoint(out, {"step": 0, "train_config": cfg.to_dict(), "model": model.state_dict(),
                          "model_info": {"size": size, "variant": variant, "num_classes": model.num_classes,
                                         "config": model.config.to_dict()},
                          "source": {"rvt_checkpoint": ckpt.name, "sha256": file_sha256(ckpt)}})
    return model.eval()


def run(args: argparse.Namespace) -> int:
    window = ms_arg(args.window_ms, "--window-ms")
    stride = ms_arg(args.stride_ms, "--stride-ms")
    model = import_rvt_checkpoint(args.ckpt, args.out, args.size, args.partition_split, args.variant, window, stride)
    cfg = model.config
    print(f"import-rvt: {args.ckpt} -> {args.out}: {args.variant}/{args.size}, {model.num_classes} classes, "
          f"{cfg.input_channels} input channels, partition_split_32 {cfg.partition_split_32}, "
          f"window {window / 1000:g} ms")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0
