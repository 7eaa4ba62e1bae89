"""`TrainConfig`: everything that defines a training run (saved in every checkpoint and in ``OUT/config.json``).

A neutral module (not in `chronofuse.train`), so loading a checkpoint for inference (`chronofuse.inference`,
`chronofuse.checkpoint`) does not import the training package.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from chronofuse.data.config import DataConfig
from chronofuse.errors import InputError

__all__ = ["RVT_BASE_BATCH", "RVT_BASE_LR", "SELECT_METRICS", "TrainConfig", "scaled_lr"]

#: RVT's reference recipe (config/general.yaml, Gen1): lr 2e-4 at batch 8, AdamW without weight decay, OneCycle
#: (linear, pct_start 0.005, div 25, final lr = max lr / 1e4, no momentum cycling), gradient clipping at 1.0.
#: RVT trains 400k steps, so its 0.005 is 2,000 warmup steps; our runs are 10²–10⁴ steps: pct_start defaults to
#: 0.05 (a few % of the run), see `chronofuse.train.optim`.
RVT_BASE_LR = 2e-4
RVT_BASE_BATCH = 8
#: the metrics `TrainConfig.select` can keep ``best.pt`` by
SELECT_METRICS = ("val_loss", "val_sAP")


def scaled_lr(global_batch: int, base_lr: float = RVT_BASE_LR, base_batch: int = RVT_BASE_BATCH) -> float:
    """Square-root scaling of RVT's lr with the global batch size (RVT's 1Mpx run: 2 GPUs × 12 → 2e-4·√3 =
    3.46e-4, the value in its config/experiment/gen4/default.yaml)."""
    return base_lr * math.sqrt(global_batch / base_batch)


@dataclass
class TrainConfig:
    """A training run.

    Attributes (units in brackets):
        data_dir, format, split, val_split, speeds: where the sequences come from (`chronofuse.data.open_sequences`);
            val_split None → no validation.
        variant, size, num_classes: the model (`chronofuse.models.build_model`); num_classes None → from the data.
        partition_split_32: RVT's attention partition split (`ModelConfig.partition_split_32`; 2, RVT's 1 Mpx
            setting; RVT's Gen1 models use 1). Configs written before the field read as 2.
        partition_size: a fixed attention partition (ph, pw) in feature px for every stage
            (`ModelConfig.partition_size`), so a model trained on crops (`train_crop`) attends over the same
            partitions on whole frames; None (default; configs written before the field): RVT's rule, a partition
            that grows with the input size.
        fpn_in_stages: the encoder stages the PAFPN reads (`ModelConfig.fpn_in_stages`): (2, 3, 4), RVT's head at
            strides 8/16/32 px (default; configs written before the field), or (1, 2, 3), a head at 4/8/16 px.
        fusion_init: the fusion module's initialisation (``paper`` | ``gate``, `chronofuse.models.fusion`).
        fusion_warmup_steps: the first steps of the run train only the fusion module (encoder, PAFPN and head
            frozen), so the future targets must be reached through it; then everything trains.
        data: windows, stride, horizon, targets, augmentation.
        steps: optimizer steps; batch_size: rows per process per step; seq_len: L steps per row (truncated BPTT).
        lr: peak learning rate, None → `scaled_lr(batch_size · world_size)`; weight_decay, clip_grad (max grad
            norm, 0 = off), pct_start (warmup fraction), div_factor (warmup starts at lr / div_factor),
            final_div_factor (final lr = lr / final_div_factor, RVT's meaning); see `chronofuse.train.optim`.
        fusion_lr_mult: lr multiple of the Cross-Time Fusion Module's parameters (fusion variants).
        stream_fraction: share of batch rows that stream (RVT mixed: 0.5); augment: training augmentation on/off.
        train_crop: (h, w) px: train on crops of this size, one random position per clip and per streamed sequence,
            cut after the augmentation (`chronofuse.data.MixedBatcher`); validation and inference see whole frames.
            Both sides must be multiples of the model's input size multiple (64 for the presets: stride 32 ×
            partition_split_32 2) and fit in the frames. None (default; configs written before the field): whole
            frames.
        val_every, ckpt_every, log_every: in steps (0 = only at the end); val_batches: limit (None = all).
        val_sap_every: steps between validation sAP evaluations (0 = none; else also at the end): causal predictions
            on every validation sequence scored at `val_sap_horizon_us` (None: the training target's horizon, Δ =
            data.horizon_us for future-target variants, 0 for observation targets), logged as ``val_sAP``,
            ``val_sAP50``, ``val_sAP75`` and, for fusion variants, ``val_sAP_nopast`` (the cached pyramid replaced
            by the present one: the fusion module's use of the past).
        select: what ``best.pt`` keeps: the lowest ``val_loss`` or the highest ``val_sAP``.
        seed: all randomness; threads: torch CPU threads (None = torch default); device: auto | cpu | cuda.
        init: checkpoint whose matching weights initialise the model (e.g. an rvt run).
    """

    data_dir: str = ""
    format: str = "simbench"
    split: str = "train"
    val_split: str | None = "val"
    speeds: list[str] | None = None
    variant: str = "chronofuse"
    size: str = "nano"
    num_classes: int | None = None
    fusion_init: str = "paper"
    fusion_warmup_steps: int = 0
    partition_split_32: int = 2
    partition_size: tuple[int, int] | None = None
    fpn_in_stages: tuple[int, int, int] = (2, 3, 4)
    data: DataConfig = field(default_factory=DataConfig)
    steps: int = 1000
    batch_size: int = 8
    seq_len: int = 5
    lr: float | None = None
    weight_decay: float = 0.0
    clip_grad: float = 1.0
    pct_start: float = 0.05
    div_factor: float = 25.0
    final_div_factor: float = 1e4
    fusion_lr_mult: float = 1.0
    stream_fraction: float = 0.5
    augment: bool = True
    train_crop: tuple[int, int] | None = None
    val_every: int = 500
    val_batches: int | None = None
    val_sap_every: int = 0
    val_sap_horizon_us: int | None = None
    select: str = "val_loss"
    ckpt_every: int = 500
    log_every: int = 10
    seed: int = 0
    threads: int | None = None
    device: str = "auto"
    init: str | None = None

    def validate(self) -> "TrainConfig":
        """Check every field (`InputError` naming the first bad one); returns self."""
        self._validate_numbers()
        self._validate_choices()
        self.data.validate()
        return self

    def _validate_numbers(self) -> None:
        if not self.data_dir:
            raise InputError("train: --data is required")
        for name in ("steps", "batch_size", "seq_len"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"train: {name} must be >= 1, got {getattr(self, name)}")
        for name in ("val_every", "ckpt_every", "log_every", "val_sap_every", "fusion_warmup_steps"):
            if int(getattr(self, name)) < 0:
                raise InputError(f"train: {name} must be >= 0, got {getattr(self, name)}")
        if self.lr is not None and not (self.lr > 0 and math.isfinite(self.lr)):
            raise InputError(f"train: lr must be a positive number, got {self.lr}")
        if self.weight_decay < 0 or self.clip_grad < 0:
            raise InputError("train: weight_decay and clip_grad must be >= 0")
        if not 0 < self.pct_start < 1 or self.div_factor <= 0 or self.final_div_factor <= 0:
            raise InputError("train: need 0 < pct_start < 1 and positive div factors")
        if not (self.fusion_lr_mult > 0 and math.isfinite(self.fusion_lr_mult)):
            raise InputError(f"train: fusion_lr_mult must be a positive number, got {self.fusion_lr_mult}")

    def _validate_choices(self) -> None:
        if self.select not in SELECT_METRICS:
            raise InputError(f"train: select must be one of {', '.join(SELECT_METRICS)}, got {self.select!r}")
        if self.select == "val_sAP" and not self.val_sap_every:
            raise InputError("train: select val_sAP needs val_sap_every > 0")
        if self.val_sap_horizon_us is not None and self.val_sap_horizon_us < 0:
            raise InputError(f"train: val_sap_horizon_us must be >= 0, got {self.val_sap_horizon_us}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise InputError(f"train: device must be auto, cpu or cuda, got {self.device!r}")
        if self.partition_split_32 not in (1, 2, 4):
            raise InputError(f"train: partition_split_32 must be 1, 2 or 4, got {self.partition_split_32}")
        if self.threads is not None and self.threads < 1:
            raise InputError(f"train: threads must be >= 1, got {self.threads}")
        part = self.partition_size
        if part is not None and not (isinstance(part, (tuple, list)) and len(part) == 2
                                     and all(isinstance(v, int) and v >= 1 for v in part)):
            raise InputError(f"train: partition_size must be (ph, pw), two positive integers, got {part!r}")
        from chronofuse.models.config import FPN_IN_STAGES
        stages = self.fpn_in_stages
        if not isinstance(stages, (tuple, list)) or tuple(stages) not in FPN_IN_STAGES \
                or not all(type(v) is int for v in stages):
            raise InputError(f"train: fpn_in_stages must be one of {', '.join(map(str, FPN_IN_STAGES))}, "
                             f"got {stages!r}")
        crop = self.train_crop
        if crop is not None and not (isinstance(crop, (tuple, list)) and len(crop) == 2
                                     and all(isinstance(v, int) and v >= 1 for v in crop)):
            raise InputError(f"train: train_crop must be (height, width) px, two positive integers, got {crop!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def model_overrides(self) -> dict[str, Any]:
        """The `chronofuse.models.ModelConfig` fields this run sets beyond its size preset and class count."""
        over: dict[str, Any] = {"partition_split_32": self.partition_split_32, "fusion_init": self.fusion_init}
        if self.partition_size is not None:
            over["partition_size"] = tuple(self.partition_size)
        if tuple(self.fpn_in_stages) != (2, 3, 4):
            over["fpn_in_stages"] = tuple(self.fpn_in_stages)
        return over

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        if isinstance(kw.get("data"), dict):
            kw["data"] = DataConfig.from_dict(kw["data"])
        for name in ("train_crop", "partition_size", "fpn_in_stages"):
            if isinstance(kw.get(name), list):  # a JSON round trip (config.json)
                kw[name] = tuple(kw[name])
        return cls(**kw)
