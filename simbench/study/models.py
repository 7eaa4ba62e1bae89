"""Study models: which detectors are trained, with what data, and how their checkpoints are shipped.

Every model gets the same budget: a shared RVT initialisation (`StudyPreset.pretrain_steps`, 1× data,
observation targets) and its own fine-tuning (`StudyPreset.steps`), × batch × sequence length. ``*_1x`` models train on the 1×
training split only, ``*_mix`` on the 1×–4× splits jointly (the paper's "Mix"). Shipped checkpoints are slim: the
model weights in fp16 plus the training config (≤ 5 MB for `nano`), loadable by `chronofuse.inference`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import torch

from chronofuse.data.config import DataConfig, ms_to_us
from chronofuse.inference import load_checkpoint
from chronofuse.train import TrainConfig, train
from chronofuse.train.checkpoint import read_checkpoint, save_checkpoint
from simbench.generate.config import format_speed
from simbench.study.presets import StudyPreset


@dataclass(frozen=True)
class ModelSpec:
    """A trained detector of the study: `variant` of `chronofuse.models`, trained on 1× or mixed speeds."""

    name: str
    variant: str
    mix: bool
    label: str


MODELS: tuple[ModelSpec, ...] = (
    ModelSpec("rvt_1x", "rvt", False, "RVT_1x"),
    ModelSpec("ft-only_1x", "ft-only", False, "FT-only_1x"),
    ModelSpec("chronofuse-nores_1x", "chronofuse-nores", False, "ChronoFuse-nores_1x"),
    ModelSpec("chronofuse_1x", "chronofuse", False, "ChronoFuse_1x"),
    ModelSpec("rvt_mix", "rvt", True, "RVT_Mix"),
    ModelSpec("chronofuse_mix", "chronofuse", True, "ChronoFuse_Mix"),
)


def data_config(preset: StudyPreset) -> DataConfig:
    """Windows, stride and horizon of the study (µs)."""
    return DataConfig(window_us=ms_to_us(preset.window_ms), stride_us=ms_to_us(preset.stride_ms),
                      horizon_us=ms_to_us(preset.horizon_ms))


#: the shared RVT run that initialises every study model (1× data, observation targets)
PRETRAIN = ModelSpec("rvt_pretrain", "rvt", False, "RVT (shared initialisation)")


def train_config(preset: StudyPreset, spec: ModelSpec, train_dir: Path, steps: int, init: Path | None = None,
                 seed: int = 0) -> TrainConfig:
    """The `TrainConfig` of one study run (same batch, sequence length and data windows for all)."""
    speeds = [format_speed(k) for k in (preset.train_speeds_mix if spec.mix else (1.0,))]
    return TrainConfig(data_dir=str(train_dir), split="train", val_split="val", speeds=speeds, variant=spec.variant,
                       size=preset.size, num_classes=3, data=data_config(preset), steps=int(steps),
                       batch_size=preset.batch_size, seq_len=preset.seq_len, lr=preset.lr,
                       val_every=int(steps), val_batches=preset.val_batches,
                       ckpt_every=max(1, min(50, int(steps))), log_every=10, seed=seed, threads=preset.threads,
                       init=None if init is None else str(init))


def _ensure_run(preset: StudyPreset, spec: ModelSpec, train_dir: Path, runs_dir: Path, steps: int,
                init: Path | None, progress: bool) -> Path:
    out = Path(runs_dir) / spec.name
    last = out / "last.pt"
    if last.is_file():
        ck = read_checkpoint(last)
        if int(ck["step"]) >= steps:
            return last
        train(TrainConfig.from_dict(ck["train_config"]), out, resume=True, progress=progress)
    else:
        train(train_config(preset, spec, train_dir, steps, init), out, resume=False, progress=progress)
    return last


def ensure_trained(preset: StudyPreset, spec: ModelSpec, train_dir: Path, runs_dir: Path,
                   progress: bool = True) -> Path:
    """Train `spec` (resuming interrupted runs) and return the path of its final ``last.pt``.

    With ``preset.pretrain_steps`` > 0 every model starts from the shared `PRETRAIN` run (trained once) and
    fine-tunes ``preset.steps`` with its own variant, targets and speeds: the same budget for every model."""
    init = None
    if preset.pretrain_steps > 0:
        init = _ensure_run(preset, PRETRAIN, train_dir, runs_dir, preset.pretrain_steps, None, progress)
    return _ensure_run(preset, spec, train_dir, runs_dir, preset.steps, init, progress)


def export_slim(src: Path, dst: Path) -> Path:
    """Write a shipped checkpoint: fp16 weights + config (no optimizer, RNG or sampler state)."""
    ck = read_checkpoint(src)
    slim = {k: ck[k] for k in ("step", "train_config", "model_info", "versions") if k in ck}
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


def load_model(path: Path) -> tuple[torch.nn.Module, TrainConfig]:
    """Model (eval mode, float32) and its training config from a full or slim checkpoint."""
    model, cfg = load_checkpoint(path)
    return model.float().eval(), cfg
