"""Presets of the motion-speed robustness study (`simbench robustness`).

A preset fixes everything that defines a study run: the synthetic data (scene, resolution, sequences, durations,
seeds), the training budget (same for every model) and the evaluation (horizon Δ). Its `digest()` names the
datasets it generates, so reruns reuse them.

- ``quick``: evaluation only, with the checkpoints shipped in ``results/robustness/checkpoints`` (trained by
  ``full``); generates the paired speed-scaled test set (identical to ``full``'s) — the README's main job.
- ``full``: generates the 1×–4× training/validation set and the test set, trains every model with the same budget,
  evaluates; resumable; sized for ≤ 2 h on a 2-core CPU machine.
- ``toy``: a few seconds end to end, for tests.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from chronofuse.errors import InputError


@dataclass(frozen=True)
class DataSpec:
    """One `simbench generate` run (units: s, px, Hz)."""

    sequences: int
    duration_s: float
    splits: tuple[float, float, float]
    seed: int


@dataclass(frozen=True)
class StudyPreset:
    """A study configuration.

    Attributes:
        scene: scene name (``scenes/<name>.yaml``).
        resolution: ``WxH`` of the sensor (px).
        dvs: DVS preset (clean / noisy / realistic).
        label_hz: ground-truth rate (Hz).
        train_data: the training/validation set (generated at every study speed).
        test_data: the paired test set (every study speed; the same scenes at each speed).
        size: model size (`chronofuse.models`).
        pretrain_steps: steps of a shared RVT run on 1× observation targets that initialises every model (the
            paper fine-tunes ChronoFuse from pretrained RVT); steps: each model's own fine-tuning steps; with
            batch_size × seq_len they make the budget, the same for every model (pretrain_steps + steps).
        threads: torch CPU threads per training/inference process (None = torch's default).
        horizon_ms, window_ms, stride_ms: Δ, window length, stride (ms).
        workers: generation processes.
        train_speeds_mix: speeds of the mixed training set.
        kalman_grid: Kalman settings searched on validation predictions of rvt_1x.
    """

    name: str
    scene: str = "mixed"
    resolution: str = "160x120"
    dvs: str = "realistic"
    label_hz: float = 30.0
    train_data: DataSpec = DataSpec(10, 3.0, (0.8, 0.2, 0.0), 1)
    test_data: DataSpec = DataSpec(6, 3.0, (0.0, 0.0, 1.0), 1000)
    size: str = "nano"
    pretrain_steps: int = 400
    steps: int = 150
    batch_size: int = 8
    seq_len: int = 4
    lr: float | None = 1e-3
    horizon_ms: float = 33.33
    window_ms: float = 33.33
    stride_ms: float = 33.33
    workers: int = 2
    threads: int | None = None
    train_speeds_mix: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0)
    val_batches: int = 20
    kalman_grid: dict[str, tuple[float, ...]] = field(default_factory=dict, hash=False, compare=False)
    needs_training: bool = True

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def digest(self, part: str) -> str:
        """Short hash of what defines the dataset `part` ("train" or "test")."""
        spec = self.train_data if part == "train" else self.test_data
        key = {"scene": self.scene, "resolution": self.resolution, "dvs": self.dvs, "label_hz": self.label_hz,
               "spec": dataclasses.asdict(spec), "part": part}
        return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]


PRESETS: dict[str, StudyPreset] = {
    "full": StudyPreset(name="full"),
    "quick": StudyPreset(name="quick", needs_training=False),
    "toy": StudyPreset(name="toy", resolution="64x48", dvs="clean", label_hz=30.0,
                       train_data=DataSpec(2, 0.4, (0.5, 0.5, 0.0), 1), test_data=DataSpec(1, 0.4, (0.0, 0.0, 1.0), 7),
                       pretrain_steps=2, steps=2, batch_size=2, seq_len=2, workers=1, val_batches=1),
}


def get_preset(name: str, **overrides: Any) -> StudyPreset:
    """A preset by name, with field overrides (``None`` values are ignored)."""
    if name not in PRESETS:
        raise InputError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    ov = {k: v for k, v in overrides.items() if v is not None}
    try:
        return dataclasses.replace(PRESETS[name], **ov)
    except TypeError as exc:
        raise InputError(f"bad preset override: {exc}") from None
