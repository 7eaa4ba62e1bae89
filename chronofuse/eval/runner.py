"""Inputs of a dataset evaluation: ground truth (labels + full label grid), predictions from a file or a checkpoint.

Sequence keys: the path of each sequence folder relative to the data folder (posix, e.g.
``speed_2x/test/seq_0003``), or its name when the data folder is the sequence itself. A predictions file may key
sequences by that relative path or, when names are unique, by the sequence name.

Predictions file (``.npz``, written by `save_predictions`): ``<key>`` → BBOX_DTYPE predictions (``t`` = t_k);
optional ``step_times/<key>`` → int64 µs step grid (so steps without boxes are known) and ``runtime_us/<key>`` →
int64 µs per step (measured runtimes, aligned with the step grid).
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.errors import InputError
from chronofuse.fileio import atomic_write_bytes
from chronofuse.io import BBOX_DTYPE

STEP_PREFIX = "step_times/"
RUNTIME_PREFIX = "runtime_us/"


@dataclass
class GroundTruth:
    """Labels of a set of sequences, keyed by sequence key; `label_times` is the full label grid where known."""

    keys: list[str]
    sequences: list[Any]
    labels: dict[str, np.ndarray]
    label_times: dict[str, np.ndarray] = field(default_factory=dict)
    class_names: tuple[str, ...] | None = None


def label_grid(meta: dict, duration_us: int) -> np.ndarray | None:
    """The label grid of ``meta.json``'s ``label_hz`` (`chronofuse.units.label_grid`), None if unknown."""
    from chronofuse.units import label_grid as grid

    hz = meta.get("label_hz") if isinstance(meta, dict) else None
    try:
        hz = float(hz) if hz is not None else None
    except (TypeError, ValueError):
        return None
    if hz is None or duration_us <= 0 or not np.isfinite(hz) or hz <= 0:
        return None
    return grid(duration_us, hz)


def load_ground_truth(data_dir: str | Path, format: str = "simbench", split: str | None = "test",
                      speeds: list[str] | None = None) -> GroundTruth:
    """Open every sequence of `split` below `data_dir` (layout rules of `chronofuse.data.open_sequences`)."""
    from chronofuse.data.sequences import open_sequences

    root = Path(data_dir)
    seqs = open_sequences(root, format=format, split=split, speeds=speeds)
    keys = []
    for s in seqs:
        p = getattr(s, "path", None)
        try:
            rel = Path(p).resolve().relative_to(root.resolve()).as_posix() if p is not None else s.name
        except ValueError:
            rel = s.name
        keys.append(s.name if rel in ("", ".") else rel)
    if len(set(keys)) != len(keys):
        raise InputError(f"{root}: duplicate sequence keys")
    labels = {k: s.labels for k, s in zip(keys, seqs)}
    grids = {}
    for k, s in zip(keys, seqs):
        g = getattr(s, "label_times", None)    # the format's own label grid where it has one
        if g is None:
            g = label_grid(s.meta, int(s.duration_us))
        if g is not None:
            grids[k] = g
    names = tuple(seqs[0].class_names) if seqs and seqs[0].class_names else None
    if names is not None:
        top = max((int(s.labels["class_id"].max()) for s in seqs if s.labels.size), default=-1)
        if top >= len(names):
            names = None
    return GroundTruth(keys=keys, sequences=seqs, labels=labels, label_times=grids, class_names=names)


def save_predictions(path: str | Path, predictions: dict[str, np.ndarray], step_times: dict | None = None,
                     runtimes_us: dict | None = None) -> None:
    """Write a predictions ``.npz`` (module docstring), atomically."""
    arrays: dict[str, np.ndarray] = {}
    for k, v in predictions.items():
        if v.dtype != BBOX_DTYPE:
            v = np.asarray(v).astype(BBOX_DTYPE)
        arrays[str(k)] = v
    for k, v in (step_times or {}).items():
        arrays[STEP_PREFIX + str(k)] = np.asarray(v, dtype=np.int64)
    for k, v in (runtimes_us or {}).items():
        arrays[RUNTIME_PREFIX + str(k)] = np.asarray(v, dtype=np.int64)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_predictions(path: str | Path, gt: GroundTruth) -> tuple[dict, dict, dict]:
    """(predictions, step_times, runtimes_us) from a ``.npz``, re-keyed to `gt.keys` (missing sequences: empty)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: predictions file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            raw = {name: z[name] for name in z.files}
    except Exception as exc:  # numpy/zipfile raise many types for corrupt files
        raise InputError(f"{path}: cannot read predictions ({type(exc).__name__}: {exc})") from None
    by_name: dict[str, str] = {}
    for k, s in zip(gt.keys, gt.sequences):
        by_name[s.name] = "" if s.name in by_name else k  # "" marks an ambiguous name

    def resolve(key: str) -> str:
        if key in gt.labels:
            return key
        k = by_name.get(key)
        if k:
            return k
        raise InputError(f"{path}: sequence {key!r} is not in the evaluated data "
                         f"(known: {', '.join(gt.keys[:5])}{', ...' if len(gt.keys) > 5 else ''})")
    preds, steps, rts = {}, {}, {}
    for name, arr in raw.items():
        if name.startswith(STEP_PREFIX):
            steps[resolve(name[len(STEP_PREFIX):])] = arr
        elif name.startswith(RUNTIME_PREFIX):
            rts[resolve(name[len(RUNTIME_PREFIX):])] = arr
        else:
            if arr.dtype.names != BBOX_DTYPE.names:
                raise InputError(f"{path}: entry {name!r} is not a BBOX_DTYPE array (dtype {arr.dtype})")
            preds[resolve(name)] = arr.astype(BBOX_DTYPE)
    if not preds:
        raise InputError(f"{path}: no prediction arrays")
    for k in gt.keys:
        preds.setdefault(k, np.zeros(0, dtype=BBOX_DTYPE))
    if steps:
        for k in gt.keys:
            steps.setdefault(k, np.unique(preds[k]["t"]))
    return preds, steps, rts


def predict_with_checkpoint(ckpt: str | Path, gt: GroundTruth, device: str = "cpu", conf_threshold: float = 0.1,
                            nms_threshold: float = 0.45, warmup: bool = True, partition_split_32: int | None = None,
                            **postprocess: Any) -> tuple[dict, dict, dict, Any]:
    """Run a checkpoint over every sequence: (predictions, step_times, measured runtimes µs, train config).

    `partition_split_32` overrides the checkpoint's (`load_checkpoint`); `postprocess`: ``score``, ``max_det``,
    ``pre_nms_topk`` of `predict_sequence`.

    Measured runtime of a step = representation + inference + decoding/NMS wall-clock time (`predict_sequence`).
    With `warmup`, the first sequence is run once untimed before.
    """
    try:
        from chronofuse.data.windows import step_times as grid_of
        from chronofuse.inference import load_checkpoint, predict_sequence
    except ImportError as exc:
        raise InputError(f"--ckpt needs chronofuse.inference and chronofuse.models ({exc})") from None
    model, cfg = load_checkpoint(ckpt, map_location=device, partition_split_32=partition_split_32)
    if warmup and gt.sequences:  # first calls are slow (allocation, kernel selection): keep them out of timings
        predict_sequence(model, gt.sequences[0], cfg.data, conf_threshold=conf_threshold,
                         nms_threshold=nms_threshold, device=device, **postprocess)
    preds, steps, rts = {}, {}, {}
    for k, s in zip(gt.keys, gt.sequences):
        timings: list[dict] = []
        preds[k] = predict_sequence(model, s, cfg.data, conf_threshold=conf_threshold, nms_threshold=nms_threshold,
                                    device=device, timings=timings, **postprocess).astype(BBOX_DTYPE)
        steps[k] = grid_of(int(s.duration_us), cfg.data)
        rts[k] = np.array([round(1000.0 * (d["repr_ms"] + d["inference_ms"] + d["postprocess_ms"]))
                           for d in timings], dtype=np.int64)
        if rts[k].size != steps[k].size:
            raise RuntimeError(f"{k}: {rts[k].size} timings for {steps[k].size} steps")
    return preds, steps, rts, cfg
