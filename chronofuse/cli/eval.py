"""`chronofuse eval`: streaming AP (sAP at availability time) of a checkpoint or of saved predictions.

Fixed-horizon protocol: predictions from events ≤ t_k scored against the ground truth at t_k + Δ (--horizon-ms;
0 = zero-delay reference). Streaming protocol: each ground-truth time is paired with the latest output available
then, given per-step runtimes (--runtime measured | const:MS | normal:MEAN,STD | uniform:LO,HI | lognormal:MEDIAN,SIGMA
| FILE of ms samples). --baseline cv|kalman extrapolates the detector's outputs by Δ first. Writes --out JSON and
prints a markdown table.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from chronofuse.cli.options import PERIOD_MS, add_device, add_partition_split, count_or_none, resolve_device
from chronofuse.units import ms_to_us

#: defaults of the flags that apply to --ckpt only (the detector's postprocessing: `Detector.postprocess`)
_CKPT_ONLY: dict[str, Any] = {"score": "obj-cls", "max_det": 100, "pre_nms_topk": 1000}


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = p.add_argument_group("data")
    d.add_argument("--data", required=True, metavar="DIR", help="dataset root or sequence folder")
    d.add_argument("--format", default="simbench", help="dataset format (default simbench)")
    d.add_argument("--split", default="test", help="split folder (default test; 'none' = no split level)")
    d.add_argument("--speeds", nargs="+", metavar="K", help="only DIR/speed_<K>x/ (default: all)")
    src = p.add_argument_group("predictions (one of)")
    src.add_argument("--ckpt", metavar="CKPT", help="checkpoint of `chronofuse train` (runs the model)")
    src.add_argument("--predictions", metavar="FILE.npz", help="saved predictions {sequence: BBOX_DTYPE} "
                     "(+ optional step_times/<seq>, runtime_us/<seq>)")
    src.add_argument("--save-predictions", metavar="FILE.npz", help="with --ckpt: also save the raw predictions")
    add_device(src, "torch device for --ckpt")
    src.add_argument("--conf-threshold", type=float, default=0.1, help="--ckpt score threshold (default 0.1)")
    src.add_argument("--score", choices=["obj-cls", "cls"], default=_CKPT_ONLY["score"],
                     help="--ckpt: detection score the AP ranks by: obj-cls = sigmoid(obj)*max sigmoid(cls) "
                          "(default), cls = max sigmoid(cls), as RVT's evaluation")
    src.add_argument("--max-det", type=count_or_none, default=_CKPT_ONLY["max_det"], metavar="N|none",
                     help=f"--ckpt: detections kept per step after NMS (default {_CKPT_ONLY['max_det']}; none = all, "
                          "as RVT)")
    src.add_argument("--pre-nms-topk", type=count_or_none, default=_CKPT_ONLY["pre_nms_topk"], metavar="N|none",
                     help=f"--ckpt: candidates NMS sees per step (default {_CKPT_ONLY['pre_nms_topk']}; none = all, "
                          "as RVT)")
    add_partition_split(src, what=" of --ckpt")
    e = p.add_argument_group("protocol")
    e.add_argument("--horizon-ms", type=str, default=PERIOD_MS, help=f"horizon Δ in ms (default {PERIOD_MS})")
    e.add_argument("--protocol", choices=["fixed", "streaming"], default="fixed")
    e.add_argument("--runtime", default=None, metavar="SPEC",
                   help="streaming runtimes: measured (per step, from --ckpt or the file's runtime_us/), or a "
                        "distribution in ms: const:30, normal:30,5, uniform:20,40, lognormal:30,0.2, or FILE")
    e.add_argument("--seed", type=int, default=0, help="seed of drawn runtimes (default 0)")
    e.add_argument("--baseline", choices=["none", "cv", "kalman"], default="none",
                   help="extrapolate the detector outputs by Δ (default none)")
    e.add_argument("--kalman-config", metavar="FILE.json", help="KalmanConfig fields as JSON (e.g. from tune_kalman)")
    e.add_argument("--tolerance-ms", type=str, default=None, help="time tolerance (default half the label period)")
    e.add_argument("--images", choices=["all", "targeted"], default="all",
                   help="fixed protocol: score every annotated frame, those no step targets as missed (default), "
                        "or only the ground-truth times some step targets")
    e.add_argument("--skip-first-ms", type=str, default="0", help="ignore ground truth before this time (default 0)")
    e.add_argument("--min-box-diag", type=float, default=0.0, help="drop boxes with diagonal < this px (default 0)")
    e.add_argument("--min-box-side", type=float, default=0.0, help="drop boxes with a side < this px (default 0)")
    e.add_argument("--motion-groups", type=int, default=3, help="motion groups (0 = off; default 3)")
    e.add_argument("--engine", choices=["faster", "pycocotools"], default="faster", help="COCO engine")
    p.add_argument("--out", required=True, metavar="FILE.json", help="results JSON")


def _kalman_config(path: str):
    import dataclasses
    import json
    from pathlib import Path

    from chronofuse.baselines import KalmanConfig
    from chronofuse.errors import InputError
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: Kalman config not found")
    try:
        d = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{p}: invalid JSON ({exc})") from None
    known = {f.name for f in dataclasses.fields(KalmanConfig)}
    if not isinstance(d, dict) or set(d) - known:
        raise InputError(f"{p}: expected an object with fields among {sorted(known)}")
    return KalmanConfig(**d)


def _check_args(args: argparse.Namespace) -> tuple[int, Any]:
    """The flag combinations `run` refuses (`InputError`); returns (horizon Δ µs, the runtime model or None)."""
    from chronofuse.errors import InputError
    from chronofuse.eval import RuntimeModel

    if (args.ckpt is None) == (args.predictions is None):
        raise InputError("give exactly one of --ckpt and --predictions")
    if args.ckpt is None and (any(getattr(args, k) != v for k, v in _CKPT_ONLY.items())
                              or args.partition_split is not None):
        raise InputError("--score, --max-det, --pre-nms-topk and --partition-split apply to --ckpt only")
    horizon = ms_to_us(args.horizon_ms)
    if horizon < 0:
        raise InputError(f"--horizon-ms must be >= 0, got {args.horizon_ms}")
    runtime_model = None
    if args.protocol == "streaming":
        if args.runtime is None:
            raise InputError("--protocol streaming needs --runtime (measured, a distribution or a file)")
        if args.runtime != "measured":
            runtime_model = RuntimeModel.parse(args.runtime)
    elif args.runtime is not None:
        raise InputError("--runtime is only used with --protocol streaming")
    if args.kalman_config is not None and args.baseline != "kalman":
        raise InputError("--kalman-config needs --baseline kalman")
    return horizon, runtime_model


def _predictions(args: argparse.Namespace, gt: Any, runtime_model: Any) -> tuple[dict, dict, dict, Any]:
    """(predictions, step times, runtimes, the checkpoint's TrainConfig or None) from --ckpt or --predictions."""
    from chronofuse.errors import InputError
    from chronofuse.eval.runner import load_predictions, predict_with_checkpoint, save_predictions

    cfg_train = None
    if args.ckpt is not None:
        preds, steps, rts, cfg_train = predict_with_checkpoint(
            args.ckpt, gt, device=resolve_device(args.device), conf_threshold=args.conf_threshold,
            partition_split_32=args.partition_split, score=args.score, max_det=args.max_det,
            pre_nms_topk=args.pre_nms_topk)
        if args.save_predictions:
            save_predictions(args.save_predictions, preds, steps, rts)
    else:
        preds, steps, rts = load_predictions(args.predictions, gt)
    if args.protocol == "streaming" and runtime_model is None:
        missing = [k for k in gt.keys if k not in rts]
        if missing:
            raise InputError(f"--runtime measured: no measured runtimes for sequence {missing[0]!r} "
                             "(use --ckpt, or a predictions file with runtime_us/<seq>)")
    return preds, steps, rts, cfg_train


def _provenance(args: argparse.Namespace, cfg_train: Any) -> dict[str, Any]:
    """The ``command`` (and, with --ckpt, ``model``) entries of the result file."""
    rec: dict[str, Any] = {"command": {"data": str(args.data), "format": args.format, "split": args.split,
                                       "ckpt": args.ckpt, "predictions": args.predictions, "baseline": args.baseline,
                                       "runtime": args.runtime, "horizon_ms": args.horizon_ms}}
    if args.ckpt is not None:
        rec["command"].update({"score": args.score, "max_det": args.max_det, "pre_nms_topk": args.pre_nms_topk,
                               "partition_split": args.partition_split})
    if cfg_train is not None:
        rec["model"] = {"variant": getattr(cfg_train, "variant", None), "size": getattr(cfg_train, "size", None),
                        "train_horizon_us": getattr(getattr(cfg_train, "data", None), "horizon_us", None)}
    return rec


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from chronofuse.baselines import extrapolate
    from chronofuse.eval import EvalConfig, evaluate_streaming, format_markdown
    from chronofuse.eval.runner import load_ground_truth
    from chronofuse.fileio import atomic_write_json

    horizon, runtime_model = _check_args(args)
    out = Path(args.out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    gt = load_ground_truth(args.data, args.format, None if args.split == "none" else args.split, args.speeds)
    preds, steps, rts, cfg_train = _predictions(args, gt, runtime_model)
    if args.baseline != "none":
        bcfg = _kalman_config(args.kalman_config) if args.kalman_config else None
        preds = extrapolate(preds, horizon, method=args.baseline, config=bcfg, step_times=steps or None)
    cfg = EvalConfig(tolerance_us=None if args.tolerance_ms is None else ms_to_us(args.tolerance_ms),
                     images=args.images, skip_first_us=ms_to_us(args.skip_first_ms), min_box_diag=args.min_box_diag,
                     min_box_side=args.min_box_side, class_names=gt.class_names, engine=args.engine,
                     motion_groups=args.motion_groups, seed=args.seed)
    res = evaluate_streaming(preds, gt.labels, horizon, protocol=args.protocol,
                             runtimes=runtime_model if runtime_model is not None else rts,
                             label_times=gt.label_times or None, step_times=steps or None, config=cfg)
    res.update(_provenance(args, cfg_train))
    atomic_write_json(out, res)
    name = args.baseline if args.baseline != "none" else (Path(args.ckpt or args.predictions).stem)
    print(format_markdown([(f"{name} @ {horizon / 1000:g} ms ({args.protocol})", res)]))
    print(f"wrote {out}", file=sys.stderr)
    return 0
