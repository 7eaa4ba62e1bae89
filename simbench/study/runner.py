"""`run_study`: the motion-speed robustness study end to end (data → models → predictions → sAP → report).

Stages, each resumable: (1) the paired test set at every study speed and, with training, the 1×–4× training set
(`simbench generate`, reused by config hash); (2) the models of `simbench.study.models.MODELS`, trained with the
same budget (``--train``) or loaded from shipped checkpoints; (3) causal predictions of every model at every speed
(cached); (4) fixed-horizon sAP at Δ for every model, RVT_1x at Δ = 0 (zero-delay reference), and RVT + constant
velocity / Kalman (Kalman tuned on validation predictions when training); (5) ``table.md``, ``results.json``,
``speed_curve.png``, ``recovery.png``.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from chronofuse.baselines.kalman import KalmanConfig
from chronofuse.errors import InputError
from chronofuse.io import atomic_write_bytes, atomic_write_json
from simbench.generate.dataset import git_commit
from simbench.study import evaluate as E
from simbench.study.datasets import ensure_dataset
from simbench.study.models import MODELS, ModelSpec, ensure_trained, export_slim, load_model, sha256
from simbench.study.presets import StudyPreset
from simbench.study.report import latency_loss, plot_recovery, plot_speed_curve, recovery, table_md

DEFAULT_CHECKPOINTS = Path("results/robustness/checkpoints")
KALMAN_FILE = "kalman.json"
PACKAGES = ("numpy", "torch", "mujoco", "h5py", "hdf5plugin", "numba", "faster-coco-eval", "pycocotools",
            "gymnasium", "scipy")


def hardware() -> str:
    cpu = platform.processor() or platform.machine()
    n = torch.get_num_threads()
    dev = f"GPU {torch.cuda.get_device_name(0)}" if torch.cuda.is_available() else "CPU only"
    return f"{platform.system()} {cpu}, {n} torch threads, {dev}"


def versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0]}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def _checkpoint_for(spec: ModelSpec, ckpt_dir: Path) -> Path:
    p = ckpt_dir / f"{spec.name}.pt"
    if not p.is_file():
        raise InputError(f"{p}: checkpoint not found (run `simbench robustness --train`, or pass --checkpoints DIR)")
    return p


def run_study(preset: StudyPreset, speeds: list[float], out: Path, train: bool = False,
              checkpoints: Path | None = None, data_root: Path = Path("data/robustness"), progress: bool = True,
              command: str = "simbench robustness") -> dict[str, Any]:
    """Run the study; returns the ``results.json`` record. See the module docstring."""
    if not speeds or any(not (k > 0) for k in speeds):
        raise InputError(f"--speeds must be positive numbers, got {speeds}")
    speeds = sorted(set(float(k) for k in speeds))
    if train and not preset.needs_training:
        raise InputError(f"preset {preset.name!r} evaluates shipped checkpoints; use --preset full with --train")
    out, data_root = Path(out), Path(data_root)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()

    ckpt_dir = out / "checkpoints" if train else Path(checkpoints or DEFAULT_CHECKPOINTS)
    if not train:
        for spec in MODELS:  # fail before any work
            _checkpoint_for(spec, ckpt_dir)

    # (1) data
    test_dir, test_rec = ensure_dataset(data_root, preset, "test", tuple(speeds), progress)
    datasets = {"test": {"path": str(test_dir), "digest": test_rec["config_digest"] if "config_digest" in test_rec
                         else preset.digest("test"), "stats": test_rec.get("stats")}}
    train_dir = None
    if train:
        train_dir, train_rec = ensure_dataset(data_root, preset, "train", tuple(preset.train_speeds_mix), progress)
        datasets["train"] = {"path": str(train_dir), "digest": preset.digest("train"), "stats": train_rec.get("stats")}
    timings["data_s"] = time.perf_counter() - t0

    # (2) models
    t1 = time.perf_counter()
    ckpts: dict[str, Path] = {}
    for spec in MODELS:
        if train:
            last = ensure_trained(preset, spec, train_dir, data_root / f"runs-{preset.digest('train')}", progress)
            ckpts[spec.name] = export_slim(last, ckpt_dir / f"{spec.name}.pt")
        else:
            ckpts[spec.name] = _checkpoint_for(spec, ckpt_dir)
    timings["train_s"] = time.perf_counter() - t1

    # (3) predictions
    t2 = time.perf_counter()
    models = {name: load_model(p) for name, p in ckpts.items()}
    data_cfg = models["rvt_1x"][1].data
    horizon = int(data_cfg.horizon_us)
    pred_dir = data_root / "predictions"
    preds: dict[str, dict[str, dict]] = {name: {} for name in models}
    gt: dict[str, tuple] = {}
    for k in speeds:
        labels, ltimes, seqs = E.load_split(test_dir, k)
        if not seqs:
            raise InputError(f"{test_dir}: no test sequences at speed {k:g}x")
        gt[str(k)] = (labels, ltimes, E.step_grid(seqs, data_cfg))
        for name, (model, cfg) in models.items():
            cache = pred_dir / f"{name}-{sha256(ckpts[name])[:12]}-{test_dir.name}-{k:g}x.npz"
            preds[name][str(k)] = E.predict_split(model, cfg.data, seqs, cache, f"predict {name} {k:g}x", progress)
        for s in seqs.values():
            s.close()
    timings["predict_s"] = time.perf_counter() - t2

    # (4) Kalman settings: tuned on validation predictions of rvt_1x (1×) when training, else shipped
    t3 = time.perf_counter()
    kalman_path = ckpt_dir / KALMAN_FILE
    tuning: list = []
    if train:
        labels, ltimes, seqs = E.load_split(train_dir, 1.0, split="val")
        vcache = pred_dir / f"rvt_1x-{sha256(ckpts['rvt_1x'])[:12]}-{train_dir.name}-val-1x.npz"
        vpreds = E.predict_split(models["rvt_1x"][0], data_cfg, seqs, vcache, "predict rvt_1x val", progress)
        kcfg, tuning = E.tune(vpreds, labels, ltimes, E.step_grid(seqs, data_cfg), horizon)
        atomic_write_json(kalman_path, asdict(kcfg))
        for s in seqs.values():
            s.close()
    elif kalman_path.is_file():
        kcfg = KalmanConfig(**json.loads(kalman_path.read_text()))
    else:
        kcfg = KalmanConfig()

    # (5) scores
    rows: dict[str, dict[str, dict]] = {}
    jobs = [(name, name, None, horizon) for name in models] + [("rvt_1x@0", "rvt_1x", None, 0)]
    jobs += [("rvt_1x+cv", "rvt_1x", "cv", horizon), ("rvt_1x+kalman", "rvt_1x", "kalman", horizon),
             ("rvt_mix+kalman", "rvt_mix", "kalman", horizon)]
    bar = tqdm(total=len(jobs) * len(speeds), desc="evaluate", unit="row", disable=not progress)
    for key, src, method, h in jobs:
        rows[key] = {}
        for k in speeds:
            labels, ltimes, steps = gt[str(k)]
            p = preds[src][str(k)]
            if method is not None:
                p = E.baseline(p, method, h, steps, kcfg)
            rows[key][str(k)] = E.score(p, labels, ltimes, steps, h)
            bar.update(1)
    bar.close()
    timings["evaluate_s"] = time.perf_counter() - t3
    timings["total_s"] = time.perf_counter() - t0

    meta = {"preset": preset.name, "scene": preset.scene, "resolution": preset.resolution, "size": preset.size,
            "horizon_ms": preset.horizon_ms, "hardware": hardware(), "command": command}
    record = {
        "meta": meta, "speeds": speeds, "preset": preset.to_dict(), "datasets": datasets,
        "checkpoints": {name: {"path": str(p), "sha256": sha256(p)} for name, p in ckpts.items()},
        "kalman": {"config": asdict(kcfg), "tuning": tuning, "tuned": bool(train)},
        "rows": rows, "latency_loss": latency_loss(rows, speeds), "recovery": recovery(rows, speeds),
        "git_commit": git_commit(), "versions": versions(), "timings_s": {k: round(v, 2) for k, v in timings.items()},
    }
    text = table_md(rows, speeds, meta)
    atomic_write_bytes(out / "table.md", text.encode())
    atomic_write_json(out / "results.json", record)
    plot_speed_curve(rows, speeds, out / "speed_curve.png", preset.horizon_ms)
    plot_recovery(rows, speeds, out / "recovery.png")
    print(text)
    return record
