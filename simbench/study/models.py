"""Study models: which detectors are trained, with what data, and how their checkpoints are shipped.

Every model gets the same budget: a shared RVT initialisation on observation targets
(`StudyPreset.pretrain_steps`; `PRETRAIN_1X` on 1× data for the ``*_1x`` models, `PRETRAIN_MIX` on the 1×–4×
splits for the ``*_mix`` models) and its own fine-tuning (`StudyPreset.steps`) at the lower `finetune_lr`, ×
batch × sequence length. ``*_1x`` models train on the 1× training split only, ``*_mix`` on the 1×–4× splits jointly
(the paper's "Mix"). A preset may train a subset (`models_of`), add `EXTRA_MODELS` (ChronoFuse on the ego-stabilised
future targets of pursuit rollouts: trained and shipped, not scored) and start the initialisations from existing weights
(`StudyPreset.pretrain_init_1x` / ``_mix``, e.g. the main study's shipped RVT checkpoints: the weights do not depend
on the input size, so a checkpoint trained at 192×128 initialises a model of any resolution). The runs are
independent once their initialisation exists, so `train_all` runs
`StudyPreset.train_workers` of them at once, one torch thread each (a 2-core machine trains two models in the time of
one). Shipped checkpoints are slim: the model weights in fp16 plus the training config (≤ 5 MB for `nano`),
loadable by `chronofuse.inference`.
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

import torch
from tqdm import tqdm

from chronofuse.checkpoint import read_checkpoint, save_checkpoint
from chronofuse.classes import NUM_SYNTHETIC_CLASSES
from chronofuse.data import DataConfig
from chronofuse.errors import InputError
from chronofuse.inference import load_checkpoint
from chronofuse.runconfig import TrainConfig
from chronofuse.train import read_log, train
from chronofuse.units import ms_to_us
from simbench.generate.config import format_speed
from simbench.resources import checkpoints_dir
from simbench.study.presets import StudyPreset


@dataclass(frozen=True)
class ModelSpec:
    """A trained detector of the study: `variant` of `chronofuse.models`, trained on 1× or mixed speeds."""

    name: str
    variant: str
    mix: bool
    label: str
    #: trains on the ego-stabilised future targets (`simbench.envs.ego_labels.FUTURE_LABELS`: the files
    #: `simbench intercept-rollouts` writes) instead of the labels at t_k + Δ; trained and shipped, not scored by
    #: the study, whose ground truth is in the camera of t_k + Δ while these boxes are in the camera of t_k
    #: (docs/INTERCEPT.md)
    future_labels: bool = False


MODELS: tuple[ModelSpec, ...] = (
    ModelSpec("rvt_1x", "rvt", False, "RVT_1x"),
    ModelSpec("ft-only_1x", "ft-only", False, "FT-only_1x"),
    ModelSpec("chronofuse-nores_1x", "chronofuse-nores", False, "ChronoFuse-nores_1x"),
    ModelSpec("chronofuse_1x", "chronofuse", False, "ChronoFuse_1x"),
    ModelSpec("rvt_mix", "rvt", True, "RVT_Mix"),
    ModelSpec("chronofuse_mix", "chronofuse", True, "ChronoFuse_Mix"),
)

#: models only a preset that names them trains (`StudyPreset.models`): ChronoFuse_1x on the ego-stabilised future
#: targets of pursuit rollouts (the ``chronofuse-stab`` agent of `simbench intercept-bench`)
EXTRA_MODELS: tuple[ModelSpec, ...] = (
    ModelSpec("chronofuse-stab_1x", "chronofuse", False, "ChronoFuse-stab_1x", future_labels=True),
)

#: the shared RVT runs that initialise the study models (observation targets)
PRETRAIN_1X = ModelSpec("rvt_pretrain", "rvt", False, "RVT (shared initialisation, 1×)")
PRETRAIN_MIX = ModelSpec("rvt_pretrain_mix", "rvt", True, "RVT (shared initialisation, mixed speeds)")


def pretrain_of(spec: ModelSpec) -> ModelSpec:
    return PRETRAIN_MIX if spec.mix else PRETRAIN_1X


def models_of(preset: StudyPreset) -> tuple[ModelSpec, ...]:
    """The models `preset` trains (`StudyPreset.models`, in `MODELS` then `EXTRA_MODELS` order; all of `MODELS`
    when empty), or InputError naming an unknown one, or a future-labels model on data without those files."""
    if not preset.models:
        return MODELS
    known = MODELS + EXTRA_MODELS
    bad = [n for n in preset.models if n not in {m.name for m in known}]
    if bad:
        raise InputError(f"preset {preset.name!r}: unknown model(s) {', '.join(bad)} "
                         f"(known: {', '.join(m.name for m in known)})")
    chosen = tuple(m for m in known if m.name in preset.models)
    stab = [m.name for m in chosen if m.future_labels]
    if stab and preset.source != "rollouts":
        raise InputError(f"preset {preset.name!r}: {', '.join(stab)} train(s) on the future-labels files of pursuit "
                         "rollouts; the preset's data (source generate) has none")
    return chosen


def scored(models: tuple[ModelSpec, ...]) -> tuple[ModelSpec, ...]:
    """The models of `models` the study scores on its test set (all but `ModelSpec.future_labels` ones)."""
    return tuple(m for m in models if not m.future_labels)


def pretrain_init(preset: StudyPreset, pretrain: ModelSpec) -> Path | None:
    """The checkpoint the shared initialisation `pretrain` starts from (`StudyPreset.pretrain_init_1x` /
    ``_mix``: a file of `simbench.resources.checkpoints_dir()` or a path), None for one from scratch; InputError if
    it is missing."""
    name = preset.pretrain_init_mix if pretrain.mix else preset.pretrain_init_1x
    if name is None:
        return None
    path = Path(name) if Path(name).is_absolute() or Path(name).parent != Path(".") else checkpoints_dir() / name
    if not path.is_file():
        raise InputError(f"preset {preset.name!r}: initialisation {path} not found (the main study's shipped "
                         "checkpoints: simbench.resources.checkpoints_dir())")
    return path


def runs_dirname(preset: StudyPreset) -> str:
    """``runs-<training-set hash>``, plus ``-i<hash>`` of the initialisations' weights where a preset starts from
    existing ones, plus ``-c<W>x<H>`` where it trains on crops (`StudyPreset.train_crop`) and ``-p<ph>x<pw>`` where
    it fixes the attention partition (`StudyPreset.partition_size`): runs from other weights, of another input size
    or another partition are never resumed."""
    inits = [pretrain_init(preset, p) for p in (PRETRAIN_1X, PRETRAIN_MIX)]
    tag = "".join(sha256(p)[:8] for p in inits if p is not None)
    crop = preset.train_crop_hw
    return f"runs-{preset.digest('train')}" + (f"-i{hashlib.sha256(tag.encode()).hexdigest()[:8]}" if tag else "") \
        + ("" if crop is None else f"-c{crop[1]}x{crop[0]}") \
        + ("" if preset.partition_size is None else "-p{}x{}".format(*preset.partition_size))


def data_config(preset: StudyPreset, future_labels: bool = False) -> DataConfig:
    """Windows, stride and horizon of the study (µs), and the histogram cache; with `future_labels`, the future
    targets come from the sequences' ego-stabilised future-labels files (`simbench.envs.ego_labels.FUTURE_LABELS`)."""
    from simbench.envs.ego_labels import FUTURE_LABELS

    return DataConfig(window_us=ms_to_us(preset.window_ms), stride_us=ms_to_us(preset.stride_ms),
                      horizon_us=ms_to_us(preset.horizon_ms), cache_mb=float(preset.cache_mb),
                      future_labels=FUTURE_LABELS if future_labels else None)


def train_config(preset: StudyPreset, spec: ModelSpec, train_dir: Path, steps: int, init: Path | None = None,
                 seed: int = 0, finetune: bool | None = None) -> TrainConfig:
    """The `TrainConfig` of one study run (same batch, sequence length, data windows and training crop for all). A
    shared initialisation (`finetune` False; from `init` or from scratch): peak lr `preset.lr`; a fine-tune (`finetune`
    True, the default when `init` is given): `preset.finetune_lr`, fusion layers × `fusion_lr_mult`."""
    speeds = [format_speed(k) for k in (preset.train_speeds_mix if spec.mix else (1.0,))]
    steps = int(steps)
    finetune = init is not None if finetune is None else bool(finetune)
    gated = spec.variant == "chronofuse"  # the residual module: the one `fusion_init` and the warm-up apply to
    return TrainConfig(data_dir=str(train_dir), split="train", val_split="val", speeds=speeds, variant=spec.variant,
                       size=preset.size, num_classes=NUM_SYNTHETIC_CLASSES,
                       data=data_config(preset, spec.future_labels), steps=steps,
                       fusion_init=preset.fusion_init if gated else "paper",
                       fusion_warmup_steps=preset.fusion_warmup_steps if gated and finetune else 0,
                       val_sap_every=min(int(preset.val_sap_every_finetune if finetune else preset.val_sap_every),
                                         steps),
                       select="val_sAP" if preset.keep == "best" else "val_loss",
                       batch_size=preset.batch_size, seq_len=preset.seq_len,
                       lr=preset.finetune_lr if finetune else preset.lr,
                       fusion_lr_mult=preset.fusion_lr_mult if finetune else 1.0, pct_start=preset.pct_start,
                       train_crop=preset.train_crop_hw, partition_size=preset.partition_size,
                       val_every=max(1, steps // 5), val_batches=preset.val_batches,
                       ckpt_every=max(1, min(100, steps)), log_every=max(1, min(25, steps)), seed=seed,
                       threads=preset.threads, device=preset.device, init=None if init is None else str(init))


@dataclass(frozen=True)
class TrainJob:
    """One training run of the study: `spec` for `steps` steps in ``runs_dir/spec.name``, from `init` (a job)."""

    spec: ModelSpec
    steps: int
    init: ModelSpec | None

    def out(self, runs_dir: Path) -> Path:
        return Path(runs_dir) / self.spec.name


def jobs_for(preset: StudyPreset, models: tuple[ModelSpec, ...] = MODELS) -> list[TrainJob]:
    """The runs of a study, initialisations first."""
    if preset.pretrain_steps <= 0:
        return [TrainJob(m, preset.steps, None) for m in models]
    pre = [p for p in (PRETRAIN_1X, PRETRAIN_MIX) if any(pretrain_of(m) == p for m in models)]
    return [TrainJob(p, preset.pretrain_steps, None) for p in pre] + \
        [TrainJob(m, preset.steps, pretrain_of(m)) for m in models]


def _done_steps(out: Path) -> int:
    last = out / "last.pt"
    if not last.is_file():
        return 0
    try:
        rows = read_log(out / "log.csv")
        return int(rows[-1]["step"]) if rows else 0
    except Exception:
        return 0


def selected(out: Path, keep: str) -> Path:
    """The checkpoint a finished run in `out` hands on under the rule `keep` (`presets.KEEP_RULES`)."""
    best = Path(out) / "best.pt"
    return best if keep == "best" and best.is_file() else Path(out) / "last.pt"


def run_job(preset: StudyPreset, job: TrainJob, train_dir: Path, runs_dir: Path, progress: bool) -> Path:
    """Train one job (resuming an interrupted run; a finished run is kept) and return the checkpoint it hands on
    (`selected`)."""
    out = job.out(runs_dir)
    last = out / "last.pt"
    if last.is_file():
        ck = read_checkpoint(last)
        if int(ck["step"]) < job.steps:
            train(TrainConfig.from_dict(ck["train_config"]), out, resume=True, progress=progress)
    elif job.init is None:  # a shared initialisation: from scratch or from the preset's weights
        train(train_config(preset, job.spec, train_dir, job.steps, pretrain_init(preset, job.spec), finetune=False),
              out, resume=False, progress=progress)
    else:
        init = selected(Path(runs_dir) / job.init.name, preset.keep)
        train(train_config(preset, job.spec, train_dir, job.steps, init), out, resume=False, progress=progress)
    return selected(out, preset.keep)


def worker_init(threads: int | None) -> None:
    """Process-pool initializer of the study's training / prediction / scoring workers: torch CPU threads."""
    if threads is not None:
        torch.set_num_threads(int(threads))


def train_all(preset: StudyPreset, train_dir: Path, runs_dir: Path, progress: bool = True,
              models: tuple[ModelSpec, ...] | None = None) -> dict[str, Path]:
    """Train every job of `jobs_for` (resumable), `preset.train_workers` at a time in separate processes, each
    fine-tune once its initialisation is done; one progress bar over all steps. `models`: default `models_of`.
    Returns {model name: the checkpoint it hands on}."""
    models = models_of(preset) if models is None else models
    jobs = jobs_for(preset, models)
    runs_dir = Path(runs_dir)
    total = sum(j.steps for j in jobs)
    bar = tqdm(total=total, desc=f"train {len(jobs)} runs", unit="step", disable=not progress, dynamic_ncols=True)
    done: dict[str, Path] = {}
    pending = list(jobs)
    running: dict[Future, TrainJob] = {}
    n = max(1, int(preset.train_workers))
    ctx = mp.get_context("spawn")  # fresh interpreters: no forked torch / OpenMP state
    with ProcessPoolExecutor(n, mp_context=ctx, initializer=worker_init, initargs=(preset.threads,)) as pool:
        while pending or running:
            for j in [j for j in pending if j.init is None or j.init.name in done][:n - len(running)]:
                pending.remove(j)
                running[pool.submit(run_job, preset, j, train_dir, runs_dir, False)] = j
            finished, _ = wait(list(running), timeout=5.0, return_when=FIRST_COMPLETED)
            for f in finished:
                j = running.pop(f)
                done[j.spec.name] = f.result()  # re-raises a worker's error
            bar.n = sum(min(_done_steps(j.out(runs_dir)), j.steps) for j in jobs)
            bar.set_postfix_str(", ".join(j.spec.name for j in running.values()))
            bar.refresh()
            if not running and pending and not finished:
                time.sleep(0.1)
    bar.n = total
    bar.close()
    return {m.name: done[m.name] for m in models}


def export_slim(src: Path, dst: Path) -> Path:
    """Write a shipped checkpoint: fp16 weights + config (no optimizer, RNG or sampler state). The config's
    ``data_dir`` and ``init`` keep only their last path component (the dataset folder, the initialising run's
    ``name/file``): a shipped file names no machine's folders."""
    ck = read_checkpoint(src)
    slim = {k: ck[k] for k in ("step", "train_config", "model_info", "versions") if k in ck}
    if isinstance(slim.get("train_config"), dict):
        tc = dict(slim["train_config"])
        if tc.get("data_dir"):
            tc["data_dir"] = Path(tc["data_dir"]).name
        if tc.get("init"):
            tc["init"] = Path(tc["init"]).parent.name + "/" + Path(tc["init"]).name
        slim["train_config"] = tc
    slim["model"] = {k: (v.half() if v.is_floating_point() else v) for k, v in ck["model"].items()}
    slim["world_size"] = ck.get("world_size", 1)
    slim["slim"] = True
    return save_checkpoint(dst, slim)


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load_model(path: Path, device: str = "cpu") -> tuple[torch.nn.Module, TrainConfig]:
    """Model (eval mode, float32) and its training config from a full or slim checkpoint."""
    model, cfg = load_checkpoint(path)
    return model.float().eval().to(device), cfg


__all__ = ["EXTRA_MODELS", "MODELS", "PRETRAIN_1X", "PRETRAIN_MIX", "ModelSpec", "TrainJob",
           "data_config", "export_slim", "jobs_for", "load_model", "models_of", "pretrain_init", "run_job",
           "runs_dirname", "scored", "selected", "sha256",
           "train_all", "train_config", "worker_init"]
