"""Study evaluation: causal predictions of every model on every test speed, extrapolation baselines, sAP rows.

Predictions are cached per (model checkpoint hash, test set, speed, score cut) as ``.npz`` so a rerun skips
finished work. Rows are scored by faster-coco-eval (`chronofuse.eval.evaluate_streaming`); `score` also returns the
per-image COCO matches (pycocotools) from which `simbench.study.stats` draws sequence-bootstrap intervals, and the
class-agnostic AP (every class mapped to one).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from chronofuse.baselines import KalmanConfig, extrapolate
from chronofuse.classes import SYNTHETIC_CLASSES
from chronofuse.data import step_times
from chronofuse.datasets import find_sequences, load_sequence
from chronofuse.datasets.simbench import sequence_label_times
from chronofuse.eval import (
    EvalConfig,
    Matches,
    class_ids_of,
    coco_datasets_of,
    coco_matches,
    evaluate_streaming,
    make_pairs,
    targeted_inputs,
    targeted_sap,
    tune_kalman,
)
from chronofuse.fileio import atomic_write_bytes
from chronofuse.inference import predict_sequence
from chronofuse.io import BBOX_DTYPE
from simbench.generate.config import speed_dirname

CLASS_NAMES = SYNTHETIC_CLASSES


def load_split(test_dir: Path, speed: float, split: str = "test") -> tuple[dict, dict, dict]:
    """Labels, ground-truth frame times and sequence objects of one speed of a test set."""
    root = Path(test_dir) / speed_dirname(speed) / split
    labels, times, seqs = {}, {}, {}
    for p in find_sequences(root, format="simbench"):
        seq = load_sequence(p, format="simbench")
        seqs[seq.name] = seq
        labels[seq.name] = seq.labels
        times[seq.name] = sequence_label_times(seq)
    return labels, times, seqs


def _save_npz(path: Path, preds: dict[str, np.ndarray]) -> None:
    buf = io.BytesIO()
    np.savez(buf, **preds)
    atomic_write_bytes(path, buf.getvalue())


def load_predictions(path: Path) -> dict[str, np.ndarray]:
    """Cached predictions {sequence: BBOX_DTYPE} written by `predict_split`."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k].astype(BBOX_DTYPE) for k in z.files}


def predict_split(model: torch.nn.Module, data_cfg: Any, seqs: dict, cache: Path, desc: str,
                  progress: bool = True, score_cut: float = 0.01, device: str = "cpu", nms_iou: float = 0.45,
                  no_past: bool = False) -> dict[str, np.ndarray]:
    """Predictions {sequence: BBOX_DTYPE} (t = t_k, score ≥ `score_cut`, class-wise NMS at `nms_iou`) of `model`
    on `seqs`, cached in `cache`; `no_past`: the fusion diagnostic of `chronofuse.inference.predict_sequence`."""
    if cache.is_file():
        return load_predictions(cache)
    preds = {}
    for name in tqdm(sorted(seqs), desc=desc, unit="seq", disable=not progress, leave=False):
        preds[name] = predict_sequence(model, seqs[name], data_cfg, conf_threshold=score_cut, nms_threshold=nms_iou,
                                       device=device, no_past=no_past)
    cache.parent.mkdir(parents=True, exist_ok=True)
    _save_npz(cache, preds)
    return preds


def step_grid(seqs: dict, data_cfg: Any) -> dict[str, np.ndarray]:
    """Every prediction step time t_k (µs) per sequence, so steps without boxes are seen by the baselines."""
    return {n: step_times(int(s.duration_us), data_cfg) for n, s in seqs.items()}


def gt_for_horizon(labels: dict, label_times: dict, steps: dict, horizon_us: int) -> dict[str, Any]:
    """Keyword arguments of `evaluate_streaming` scoring only the frames the steps target at this horizon
    (`chronofuse.eval.targeted`)."""
    return targeted_inputs(labels, label_times, steps, horizon_us, CLASS_NAMES)


def score(preds: dict, labels: dict, label_times: dict, steps: dict, horizon_us: int) -> dict[str, Any]:
    """Fixed-horizon sAP (percent) of predictions against ground truth at t_k + horizon, on the targeted frames."""
    return targeted_sap(preds, labels, label_times, steps, horizon_us, CLASS_NAMES)


def _one_class(boxes: dict) -> dict:
    out = {}
    for n, b in boxes.items():
        b = b.copy()
        b["class_id"] = 0
        out[n] = b
    return out


def score_with_matches(preds: dict, labels: dict, label_times: dict, steps: dict, horizon_us: int
                       ) -> tuple[dict[str, Any], Matches, list[str], np.ndarray]:
    """`score` plus ``sAP_agnostic`` (classes merged), and the bootstrap inputs: the per-image COCO matches, the
    sequence names and the sequence index of every image (the same pairing as the row)."""
    row = score(preds, labels, label_times, steps, horizon_us)
    kw = gt_for_horizon(labels, label_times, steps, horizon_us)
    labs = kw.pop("labels")
    kw.pop("class_names")
    agn = evaluate_streaming(_one_class(preds), _one_class(labs), horizon_us=horizon_us, class_names=("object",), **kw)
    row["sAP_agnostic"] = agn["sAP"]
    row["sAP50_agnostic"] = agn["sAP50"]
    pairs = make_pairs(preds, labs, horizon_us, label_times=kw["label_times"], step_times=kw["step_times"],
                       config=EvalConfig(tolerance_us=kw["tolerance_us"]))
    gt, dt = coco_datasets_of(pairs, class_ids_of(pairs, CLASS_NAMES))
    return row, coco_matches(gt, dt), list(pairs.sequences), np.asarray(pairs.img_seq)


def tune(preds: dict, labels: dict, label_times: dict, steps: dict, horizon_us: int) -> tuple[KalmanConfig, list]:
    """Kalman settings maximising sAP at `horizon_us` on validation predictions (`tune_kalman`'s grid)."""
    kw = gt_for_horizon(labels, label_times, steps, horizon_us)
    return tune_kalman(preds, kw.pop("labels"), horizon_us, **kw)


def baseline(preds: dict, method: str, horizon_us: int, steps: dict, kalman: KalmanConfig | None) -> dict:
    """Constant-velocity or Kalman extrapolation of `preds` to t_k + horizon (causal)."""
    return extrapolate(preds, horizon_us, method=method, config=kalman if method == "kalman" else None,
                       step_times=steps)
