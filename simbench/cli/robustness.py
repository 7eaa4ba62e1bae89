"""`simbench robustness`: the paper's motion-speed study (sAP at Δ for 1×–4× motion)."""

from __future__ import annotations

import argparse
from pathlib import Path

#: where each preset writes by default: only a full (training) run replaces the committed record
DEFAULT_OUT = {"full": Path("results/robustness"), "quick": Path("results/robustness/quick"),
               "gpu": Path("results/robustness/gpu"), "toy": Path("results/robustness/toy"),
               "intercept": Path("results/intercept-detectors"),
               "intercept-toy": Path("results/intercept-detectors/toy")}
PRESET_NAMES = tuple(DEFAULT_OUT)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speeds", type=float, nargs="+", default=[1.0, 2.0, 3.0, 4.0], metavar="K",
                   help="test speed multipliers (default: 1 2 3 4)")
    p.add_argument("--scene", default=None, help="scene name (default: the preset's, mixed)")
    p.add_argument("--preset", default="quick", choices=PRESET_NAMES,
                   help="quick: evaluate shipped checkpoints on 4 test sequences a speed (default); full: generate + "
                        "train + evaluate on a 2-core CPU; gpu: a larger sensor and model for one CUDA GPU; toy: "
                        "tests; intercept: the interception detectors, trained on pursuit rollouts (checkpoints "
                        "named for intercept-bench --ckpt-dir); intercept-toy: its tests")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--train", action="store_true", help="train every model (full/toy/intercept presets)")
    g.add_argument("--ckpt-dir", type=Path, default=None, metavar="DIR",
                   help="folder of checkpoints to evaluate (default: the shipped ones, simbench.resources."
                        "checkpoints_dir(): results/robustness/checkpoints in a checkout, inside the package when "
                        "installed; intercept presets: OUT/checkpoints of their --train run)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: results/robustness for --train runs, results/robustness/quick for "
                        "the quick preset, so evaluating never overwrites the committed full-run record)")
    p.add_argument("--data-root", type=Path, default=Path("data/robustness"),
                   help="where generated datasets, training runs and cached predictions live")
    p.add_argument("--workers", type=int, default=None, help="generation processes (default: the preset's)")
    p.add_argument("--steps", type=int, default=None, help="override the training steps of the preset")
    p.add_argument("--device", default=None, choices=["cpu", "cuda", "auto"],
                   help="torch device for training and inference (default: the preset's; gpu: cuda)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--table-only", action="store_true",
                   help="compute nothing: rewrite OUT/table.md from the record OUT/results.json with this "
                        "checkout's report (e.g. after a change to the report's sections)")


def run(args: argparse.Namespace) -> int:
    from chronofuse.errors import InputError
    from simbench.resources import checkpoints_dir
    from simbench.study import get_preset, run_study

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.steps is not None and args.steps < 1:
        raise InputError(f"--steps must be >= 1, got {args.steps}")
    device = args.device
    if device == "auto":
        import torch
        device = "cuda" if torch.cuda.is_available() else "cpu"
    preset = get_preset(args.preset, scene=args.scene, workers=args.workers, steps=args.steps, device=device)
    if args.train and args.preset == "quick":
        preset = get_preset("full", scene=args.scene, workers=args.workers, steps=args.steps, device=device)
    command = (f"simbench robustness --speeds {' '.join(f'{k:g}' for k in args.speeds)} --preset {preset.name}"
               + (" --train" if args.train else "") + (f" --steps {args.steps}" if args.steps else "")
               + (f" --device {args.device}" if args.device else ""))
    out = args.out if args.out is not None else DEFAULT_OUT[preset.name]
    if args.table_only:
        from simbench.study.report import rewrite_table

        print(rewrite_table(out), end="")
        return 0
    if args.ckpt_dir is not None or args.train:
        checkpoints = args.ckpt_dir
    else:
        checkpoints = checkpoints_dir() if preset.source == "generate" else DEFAULT_OUT[preset.name] / "checkpoints"
    run_study(preset, args.speeds, out, train=args.train, checkpoints=checkpoints, data_root=args.data_root,
              progress=not args.no_progress, command=command)
    return 0
