"""`run_study`: the motion-speed robustness study end to end (data → models → predictions → sAP → report).

Stages, each resumable (`run_study` calls them in this order):
1. `_datasets`: with training, the 1×–4× training set (`simbench generate`, or pursuit rollouts for a
   ``rollouts`` preset; reused by config hash);
2. `_models`: the preset's models (`simbench.study.models.models_of`), trained with the same budget, two at a time
   (``--train``; `simbench.study.models.train_all`), or the shipped checkpoints; then `_datasets` again: the
   paired test set at every study speed (after training, so the checkpoints land as early as they can);
3. `_eval_settings`: NMS IoU and score cut chosen on the 1× validation split when training (else the shipped
   ``eval.json``), and the Kalman settings tuned on validation predictions of RVT_1x;
4. `_predict`: causal predictions of every model at every speed (cached; in parallel processes), and of every
   fusion model with its past removed (the ``@no-past`` rows);
5. `_score`: fixed-horizon sAP of every row of `ROWS` — every model at Δ, RVT_1x at Δ = 0 (zero-delay reference),
   RVT + constant velocity / Kalman — with 95 % sequence-bootstrap intervals (`simbench.study.stats`);
6. `_write`: ``table.md``, ``results.json``, ``speed_curve.png`` (with interval bars), ``recovery.png``,
   ``curves.png`` (learning curves and validation sAP, when training); when training also every run's
   ``logs/<run>.csv`` and ``data.md`` (`simbench.study.record`).
"""

from __future__ import annotations

import itertools
import json
import multiprocessing as mp
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from chronofuse.baselines import KalmanConfig
from chronofuse.errors import InputError
from chronofuse.eval import replicate_aps, resample_draws
from chronofuse.fileio import atomic_write_bytes, atomic_write_json
from chronofuse.units import ms_to_us
from simbench.generate.dataset import git_commit
from simbench.resources import checkpoints_dir
from simbench.study import evaluate as E
from simbench.study.datasets import ensure_dataset
from simbench.study.models import (
    MODELS,
    PRETRAIN_1X,
    PRETRAIN_MIX,
    ModelSpec,
    export_slim,
    load_model,
    models_of,
    pretrain_init,
    runs_dirname,
    scored,
    sha256,
    train_all,
    worker_init,
)
from simbench.study.presets import StudyPreset
from simbench.study.record import write_record_extras
from simbench.study.report import latency_loss, plot_curves, plot_recovery, plot_speed_curve, recovery, table_md
from simbench.study.stats import intervals, ratio_ci, recovery_ci

#: the shipped checkpoints (package data of a wheel, results/robustness/checkpoints in a checkout)
DEFAULT_CHECKPOINTS = checkpoints_dir()
KALMAN_FILE = "kalman.json"
#: the evaluation settings chosen on validation (NMS IoU, score cut), beside the checkpoints
EVAL_FILE = "eval.json"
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


def _checkpoint_for(preset: StudyPreset, spec: ModelSpec, ckpt_dir: Path) -> Path:
    p = ckpt_dir / preset.ckpt_file(spec.name)
    if not p.is_file():
        raise InputError(f"{p}: checkpoint not found (run `simbench robustness --train`, or pass --ckpt-dir DIR)")
    return p


@dataclass(frozen=True)
class Row:
    """A row of the study: `model`'s predictions (with its past removed if `no_past`), optionally extrapolated by
    `method` (cv | kalman), scored at Δ (`delta`) or at 0."""

    key: str
    model: str
    method: str | None = None
    delta: bool = True
    no_past: bool = False


#: the fusion models, whose ``<model>@no-past`` rows measure their use of the past
FUSION_MODELS = tuple(s.name for s in MODELS if s.variant.startswith("chronofuse"))
ROWS: tuple[Row, ...] = tuple(Row(s.name, s.name) for s in MODELS) + (
    Row("rvt_1x@0", "rvt_1x", delta=False), Row("rvt_1x+cv", "rvt_1x", "cv"),
    Row("rvt_1x+kalman", "rvt_1x", "kalman"), Row("rvt_mix+kalman", "rvt_mix", "kalman")) + tuple(
    Row(f"{m}@no-past", m, no_past=True) for m in FUSION_MODELS)


@dataclass(frozen=True)
class EvalSettings:
    """Post-processing of every scored prediction: class-wise NMS IoU and score cut."""

    nms_iou: float
    score_cut: float

    @property
    def tag(self) -> str:
        return f"n{self.nms_iou:g}-c{self.score_cut:g}"


def _pool(preset: StudyPreset) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max(1, int(preset.train_workers)), mp_context=mp.get_context("spawn"),
                               initializer=worker_init, initargs=(preset.threads,))


def _predict_task(ckpt: str, split_dir: str, speed: float, split: str, cache: str, settings: EvalSettings,
                  device: str, no_past: bool) -> str:
    model, cfg = load_model(Path(ckpt), device)
    _, _, seqs = E.load_split(Path(split_dir), speed, split=split)
    try:
        E.predict_split(model, cfg.data, seqs, Path(cache), "", False, settings.score_cut, device,
                        nms_iou=settings.nms_iou, no_past=no_past)
    finally:
        for s in seqs.values():
            s.close()
    return cache


def _run_predictions(preset: StudyPreset, tasks: list[tuple], desc: str, progress: bool) -> None:
    """Run `_predict_task` argument tuples whose cache file is missing, `preset.train_workers` at a time."""
    todo = [t for t in tasks if not Path(t[4]).is_file()]
    if not todo:
        return
    with _pool(preset) as pool:
        for _ in tqdm(pool.map(_predict_task, *zip(*todo)), total=len(todo), desc=desc, unit="split",
                      disable=not progress):
            pass


def _score_task(key: str, cache: str, method: str | None, horizon: int, kcfg: KalmanConfig, test_dir: str,
                speed: float, data_cfg: Any, draws: np.ndarray, names: list[str]) -> tuple[str, float, dict, Any]:
    labels, ltimes, seqs = E.load_split(Path(test_dir), speed)
    steps = E.step_grid(seqs, data_cfg)
    for s in seqs.values():
        s.close()
    p = E.load_predictions(Path(cache))
    if method is not None:
        p = E.baseline(p, method, horizon, steps, kcfg)
    row, matches, seq_names, img_seq = E.score_with_matches(p, labels, ltimes, steps, horizon)
    reps = None
    if len(draws):
        index = {n: i for i, n in enumerate(names)}
        reps = replicate_aps(matches, np.array([index[seq_names[i]] for i in img_seq], np.int64), draws)
    return key, speed, row, reps


@dataclass
class _Run:
    """What the stages of one study run share."""

    preset: StudyPreset
    speeds: list[float]
    out: Path
    data_root: Path
    train: bool
    progress: bool
    ckpt_dir: Path
    train_dir: Path | None = None
    test_dir: Path | None = None
    runs_dir: Path | None = None

    @property
    def models(self) -> tuple[ModelSpec, ...]:
        return models_of(self.preset)

    @property
    def rows(self) -> tuple[Row, ...]:
        """The rows this run scores: those of `ROWS` whose model the preset has, without the ``@no-past`` ones
        unless the preset asks for them."""
        names = {m.name for m in self.models}
        return tuple(r for r in ROWS if r.model in names and (self.preset.no_past_rows or not r.no_past))

    @property
    def pred_dir(self) -> Path:
        return self.data_root / "predictions"

    def cache(self, name: str, ckpt: Path, split_dir: Path, split: str, speed: float, settings: EvalSettings,
              no_past: bool = False) -> Path:
        """The cached predictions of one checkpoint on one split and speed."""
        tag = "-nopast" if no_past else ""
        part = "" if split == "test" else f"-{split}"
        return self.pred_dir / (f"{name}{tag}-{sha256(ckpt)[:12]}-{split_dir.name}{part}-{speed:g}x-"
                                f"{settings.tag}.npz")


def _shown(path: Path, *bases: Path) -> str:
    """`path` as the record shows it: relative to the first of `bases` that holds it (the data root, the output
    folder), else its name — records name no machine's folders."""
    for base in bases:
        try:
            return Path(path).resolve().relative_to(Path(base).resolve()).as_posix()
        except ValueError:
            continue
    return Path(path).name


def _datasets(run: _Run, part: str) -> dict[str, Any]:
    """Stage 1: the training set (``part="train"``, only with ``--train``) or the paired test set (``"test"``).
    With ``--train`` the test set is made after training, so the checkpoints land as early as they can."""
    preset = run.preset
    if part == "train":
        run.train_dir, rec = ensure_dataset(run.data_root, preset, "train", tuple(preset.train_speeds_mix),
                                            run.progress)
        return {"path": _shown(run.train_dir, run.data_root), "digest": preset.digest("train"),
                "stats": rec.get("stats")}
    run.test_dir, rec = ensure_dataset(run.data_root, preset, "test", tuple(run.speeds), run.progress)
    return {"path": _shown(run.test_dir, run.data_root), "digest": preset.digest("test"),
            "stats": rec.get("stats"), "sequences_per_speed": preset.test_data.sequences}


def _models(run: _Run) -> dict[str, Path]:
    """Stage 2: every model's checkpoint — trained and exported slim (``--train``), or the shipped ones."""
    run.runs_dir = run.data_root / runs_dirname(run.preset)
    if not run.train:
        # the scored models must be there; an unscored extra (the ego-stabilised ChronoFuse) is passed on if present
        needed = scored(run.models)
        return {m.name: _checkpoint_for(run.preset, m, run.ckpt_dir) for m in run.models
                if m in needed or (run.ckpt_dir / run.preset.ckpt_file(m.name)).is_file()}
    handed_on = train_all(run.preset, run.train_dir, run.runs_dir, run.progress, run.models)
    return {spec.name: export_slim(handed_on[spec.name], run.ckpt_dir / run.preset.ckpt_file(spec.name))
            for spec in run.models}


def _inits(preset: StudyPreset) -> dict[str, Any]:
    """The weights each shared initialisation starts from (None: from scratch), with their sha256."""
    out: dict[str, Any] = {}
    for p in (PRETRAIN_1X, PRETRAIN_MIX):
        path = pretrain_init(preset, p)
        out[p.name] = None if path is None else {"from": path.name, "sha256": sha256(path),
                                                  "folder": "simbench.resources.checkpoints_dir()"
                                                  if path.parent == DEFAULT_CHECKPOINTS else "given path"}
    return out


def _val_split(run: _Run, data_cfg: Any) -> tuple[dict, dict, dict]:
    """Labels, ground-truth frame times and step grid of the 1× validation split (read once)."""
    labels, ltimes, seqs = E.load_split(run.train_dir, 1.0, split="val")
    steps = E.step_grid(seqs, data_cfg)
    for s in seqs.values():
        s.close()
    return labels, ltimes, steps


def _eval_settings(run: _Run, ckpts: dict[str, Path], data_cfg: Any, horizon: int
                   ) -> tuple[EvalSettings, list[dict]]:
    """Stage 3a: the NMS IoU and score cut of highest mean validation sAP at Δ over the models (1× validation
    split), when training; else the shipped ``eval.json`` (or the preset's first values)."""
    preset, path = run.preset, run.ckpt_dir / EVAL_FILE
    if not run.train:
        if path.is_file():
            d = json.loads(path.read_text())
            return EvalSettings(float(d["nms_iou"]), float(d["score_cut"])), d.get("tuning", [])
        return EvalSettings(preset.nms_ious[0], preset.score_cuts[0]), []
    lowest = min(preset.score_cuts)
    names = [m.name for m in scored(run.models)]  # the scored models (not the ego-stabilised ones)
    tasks = [(str(ckpts[n]), str(run.train_dir), 1.0, "val",
              str(run.cache(n, ckpts[n], run.train_dir, "val", 1.0, EvalSettings(nms, lowest))),
              EvalSettings(nms, lowest), preset.device, False) for n in names for nms in preset.nms_ious]
    _run_predictions(preset, tasks, "validation predictions", run.progress)
    labels, ltimes, steps = _val_split(run, data_cfg)
    tuning = []
    for nms, cut in itertools.product(preset.nms_ious, preset.score_cuts):
        saps = {}
        for n in names:
            p = E.load_predictions(run.cache(n, ckpts[n], run.train_dir, "val", 1.0, EvalSettings(nms, lowest)))
            kept = {k: v[v["class_confidence"] >= cut] for k, v in p.items()}
            saps[n] = E.score(kept, labels, ltimes, steps, horizon)["sAP"]
        tuning.append({"nms_iou": nms, "score_cut": cut, "val_sAP": saps,
                       "mean_val_sAP": float(np.mean([v or 0.0 for v in saps.values()]))})
    best = max(tuning, key=lambda t: t["mean_val_sAP"])
    settings = EvalSettings(best["nms_iou"], best["score_cut"])
    atomic_write_json(path, {**asdict(settings), "tuning": tuning,
                             "rule": "highest mean validation sAP at Δ over the models, 1× validation split"})
    return settings, tuning


def _kalman(run: _Run, ckpts: dict[str, Path], settings: EvalSettings, data_cfg: Any, horizon: int
            ) -> tuple[KalmanConfig, list]:
    """Stage 3b: Kalman settings tuned on the validation predictions of rvt_1x (1×) when training, else shipped."""
    path = run.ckpt_dir / KALMAN_FILE
    if not run.train:
        return (KalmanConfig(**json.loads(path.read_text())) if path.is_file() else KalmanConfig()), []
    vcache = run.cache("rvt_1x", ckpts["rvt_1x"], run.train_dir, "val", 1.0, settings)
    _run_predictions(run.preset, [(str(ckpts["rvt_1x"]), str(run.train_dir), 1.0, "val", str(vcache), settings,
                                   run.preset.device, False)], "validation predictions", run.progress)
    labels, ltimes, seqs = E.load_split(run.train_dir, 1.0, split="val")
    kcfg, tuning = E.tune(E.load_predictions(vcache), labels, ltimes, E.step_grid(seqs, data_cfg), horizon)
    for s in seqs.values():
        s.close()
    atomic_write_json(path, asdict(kcfg))
    return kcfg, tuning


def _predict(run: _Run, ckpts: dict[str, Path], settings: EvalSettings) -> dict[tuple[str, float], Path]:
    """Stage 4: the cached test predictions of every row's model (and past setting) at every speed."""
    cache = {(r.key, k): run.cache(r.model, ckpts[r.model], run.test_dir, "test", k, settings, r.no_past)
             for r in run.rows for k in run.speeds}
    tasks = {str(c): (str(ckpts[r.model]), str(run.test_dir), k, "test", str(c), settings, run.preset.device,
                      r.no_past) for r in run.rows for k in run.speeds for c in [cache[(r.key, k)]]}
    _run_predictions(run.preset, list(tasks.values()), "predict", run.progress)
    return cache


def _test_names(run: _Run) -> list[str]:
    """The test sequences, the same at every speed (a paired test set), or InputError."""
    names = None
    for k in run.speeds:
        _, _, seqs = E.load_split(run.test_dir, k)
        if not seqs:
            raise InputError(f"{run.test_dir}: no test sequences at speed {k:g}x")
        got = sorted(seqs)
        for s in seqs.values():
            s.close()
        if names is not None and got != names:
            raise InputError(f"{run.test_dir}: the test sequences differ between speeds (not a paired test set)")
        names = got
    return names


def _score(run: _Run, cache: dict, kcfg: KalmanConfig, data_cfg: Any, horizon: int
           ) -> tuple[dict, dict[str, Any], int]:
    """Stage 5: every row at every speed, with paired sequence-bootstrap replicates; returns (rows, uncertainty,
    number of test sequences)."""
    preset, names = run.preset, _test_names(run)
    draws = resample_draws(len(names), preset.bootstrap, seed=0) if preset.bootstrap > 0 else np.zeros((0, 0))
    tasks = [(r.key, str(cache[(r.key, k)]), r.method, horizon if r.delta else 0, kcfg, str(run.test_dir), k,
              data_cfg, draws, names) for r in run.rows for k in run.speeds]
    rows: dict[str, dict[str, dict]] = {r.key: {} for r in run.rows}
    replicates: dict[str, dict[str, Any]] = {r.key: {} for r in run.rows}
    with _pool(preset) as pool:
        for key, k, row, reps in tqdm(pool.map(_score_task, *zip(*tasks)), total=len(tasks), desc="evaluate",
                                      unit="row", disable=not run.progress):
            rows[key][str(k)] = row
            replicates[key][str(k)] = reps
    ks = [str(k) for k in run.speeds]
    unc: dict[str, Any] = {"method": "95 % percentile interval, paired bootstrap over test sequences",
                           "resamples": int(preset.bootstrap), "sequences": len(names)}
    if preset.bootstrap > 0:
        unc.update(intervals(replicates, ks))
        unc["ratio_mix"] = ratio_ci(replicates, "chronofuse_mix", "rvt_mix", ks)
        unc["recovery"] = {key: {k: recovery_ci(replicates, key, k) for k in ks}
                           for key in ("rvt_1x+cv", "rvt_1x+kalman", "ft-only_1x", "chronofuse_1x")
                           if key in replicates}
    return rows, unc, len(names)


def _write(run: _Run, record: dict[str, Any]) -> None:
    """Stage 6: table, record and figures."""
    rows, speeds, meta, unc = record["rows"], record["speeds"], record["meta"], record["uncertainty"]
    text = table_md(rows, speeds, meta, unc)
    atomic_write_bytes(run.out / "table.md", text.encode())
    atomic_write_json(run.out / "results.json", record)
    plot_speed_curve(rows, speeds, run.out / "speed_curve.png", run.preset.horizon_ms, unc.get("rows"))
    plot_recovery(rows, speeds, run.out / "recovery.png")
    if run.train:
        plot_curves(run.runs_dir, run.out / "curves.png")
        write_record_extras(run.preset, run.runs_dir, {"train": run.train_dir, "test": run.test_dir}, run.out,
                            ms_to_us(run.preset.horizon_ms))
    print(text)


def run_study(preset: StudyPreset, speeds: list[float], out: Path, train: bool = False,
              checkpoints: Path | None = None, data_root: Path = Path("data/robustness"), progress: bool = True,
              command: str = "simbench robustness") -> dict[str, Any]:
    """Run the study; returns the ``results.json`` record. See the module docstring."""
    if not speeds or any(not (k > 0) for k in speeds):
        raise InputError(f"--speeds must be positive numbers, got {speeds}")
    if train and not preset.needs_training:
        raise InputError(f"preset {preset.name!r} evaluates shipped checkpoints; use --preset full with --train")
    if preset.device == "cuda" and not torch.cuda.is_available():
        raise InputError(f"preset {preset.name!r} trains on CUDA, but no CUDA device is available")
    run = _Run(preset, sorted(set(float(k) for k in speeds)), Path(out), Path(data_root), train, progress,
               Path(out) / "checkpoints" if train else Path(checkpoints or DEFAULT_CHECKPOINTS))
    run.out.mkdir(parents=True, exist_ok=True)
    if preset.threads is not None:
        torch.set_num_threads(int(preset.threads))
    if not train:
        for spec in scored(run.models):  # fail before any work (unscored extras are optional)
            _checkpoint_for(preset, spec, run.ckpt_dir)
    elif preset.pretrain_init_1x or preset.pretrain_init_mix:
        _inits(preset)  # a missing initialisation fails before any work
    clock = {"start": time.perf_counter()}
    datasets = {"train": _datasets(run, "train")} if train else {}
    clock["train_data"] = time.perf_counter()
    ckpts = _models(run)
    clock["models"] = time.perf_counter()
    datasets["test"] = _datasets(run, "test")
    clock["train"] = clock["test_data"] = time.perf_counter()
    horizon = ms_to_us(preset.horizon_ms)
    data_cfg = load_model(ckpts["rvt_1x"])[1].data
    settings, eval_tuning = _eval_settings(run, ckpts, data_cfg, horizon)
    kcfg, kalman_tuning = _kalman(run, ckpts, settings, data_cfg, horizon)
    cache = _predict(run, ckpts, settings)
    clock["predict"] = time.perf_counter()
    rows, uncertainty, n_test = _score(run, cache, kcfg, data_cfg, horizon)
    clock["evaluate"] = time.perf_counter()
    data_s = (clock["train_data"] - clock["start"]) + (clock["test_data"] - clock["models"])
    timings = {"data_s": data_s, "train_s": clock["models"] - clock["train_data"],
               "predict_s": clock["predict"] - clock["train"], "evaluate_s": clock["evaluate"] - clock["predict"],
               "total_s": clock["evaluate"] - clock["start"]}
    meta = {"preset": preset.name, "source": preset.source, "scene": preset.scene, "resolution": preset.resolution,
            "size": preset.size,
            "horizon_ms": preset.horizon_ms, "hardware": hardware(), "command": command,
            "score_cut": settings.score_cut, "nms_iou": settings.nms_iou, "test_sequences": n_test,
            "test_subset": preset.name == "quick", "keep": preset.keep}
    record = {
        "meta": meta, "speeds": run.speeds, "preset": preset.to_dict(), "datasets": datasets,
        "initialisations": _inits(preset) if train else None,
        "checkpoints": {name: {"path": _shown(p, run.out, run.ckpt_dir), "sha256": sha256(p)}
                        for name, p in ckpts.items()},
        "kalman": {"config": asdict(kcfg), "tuning": kalman_tuning, "tuned": bool(train)},
        "eval_settings": {**asdict(settings), "tuning": eval_tuning, "tuned": bool(train)},
        "rows": rows, "uncertainty": uncertainty, "latency_loss": latency_loss(rows, run.speeds),
        "recovery": recovery(rows, run.speeds),
        "git_commit": git_commit(), "versions": versions(), "timings_s": {k: round(v, 2) for k, v in timings.items()},
    }
    _write(run, record)
    return record
