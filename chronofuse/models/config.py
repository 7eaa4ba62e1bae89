"""Model configurations: size presets and variants.

The `tiny`/`small`/`base` presets are RVT's (Gehrig & Scaramuzza, CVPR 2023, `config/model/maxvit_yolox/default.yaml`
and `config/experiment/*/{tiny,small}.yaml`): embed dim 32/48/64, stage dims embed·(1, 2, 4, 8), one MaxViT block
(window + grid attention) per stage, head dim 32 (small: 24), MLP ratio 4 (GELU, not gated), LayerScale 1e-5,
overlapping conv downsampling + LayerNorm, plain 1×1-conv LSTM per stage, YOLOX PAFPN over stages 2–4 with depth
0.33/0.33/0.67, YOLOX head width = 256 · stage-4 dim / 1024 (hidden = 2·embed dim). `nano` is ours: embed dim 16,
for CPU. `fpn_in_stages` (1, 2, 3) is ours too: a finer pyramid (`FPN_IN_STAGES`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from chronofuse.classes import NUM_SYNTHETIC_CLASSES

#: detector variants: name -> (uses_fusion, future_targets, fusion_residual)
VARIANTS: dict[str, tuple[bool, bool, bool]] = {
    "rvt": (False, False, False),              # RVT baseline, trained on observation-time targets
    "ft-only": (False, True, False),           # same network, future targets
    "chronofuse": (True, True, True),          # + Cross-Time Fusion, F~ = F + R
    "chronofuse-nores": (True, True, False),   # fusion without identity path, F~ = R
}

#: the encoder stages the PAFPN may read (`ModelConfig.fpn_in_stages`), one pyramid level each: RVT's (2, 3, 4), levels
#: at strides 8/16/32 px with the default stem (the default), or (1, 2, 3), levels at 4/8/16 px: a head one octave
#: finer for small objects (stage 4 is then not built)
FPN_IN_STAGES: tuple[tuple[int, int, int], ...] = ((2, 3, 4), (1, 2, 3))


@dataclass(frozen=True)
class ModelConfig:
    """Architecture hyper-parameters (names follow RVT's config).

    `partition_size` None means RVT's rule: the (padded) input (H, W) gives the partition size
    (H / (32·partition_split_32), W / (32·partition_split_32)), the same for window and grid attention in every
    stage, so H and W must be multiples of 32·partition_split_32 (the model pads to that, see
    `Detector.input_size_multiple`). A fixed (ph, pw) instead needs H, W multiples of 32·ph, 32·pw.
    `fusion_init`: initialisation of the Cross-Time Fusion Module, ``paper`` or ``gate`` (`chronofuse.models.fusion`).
    `fpn_in_stages`: the encoder stages whose maps the PAFPN reads, one pyramid level each (`FPN_IN_STAGES`): RVT's
    (2, 3, 4) (levels at strides 8/16/32 px, the default) or (1, 2, 3) (strides 4/8/16 px). The encoder builds the
    stages up to the last one read (`num_stages`), the head keeps the default width (256 · stage-4 dim / 1024), and
    the input size multiple stays the stride-32 one, so stages 1–3 attend over the same partitions either way.
    """

    input_channels: int = 20
    embed_dim: int = 64
    dim_multiplier: tuple[int, int, int, int] = (1, 2, 4, 8)
    num_blocks: tuple[int, int, int, int] = (1, 1, 1, 1)
    stem_patch_size: int = 4
    downsample_overlap: bool = True
    dim_head: int = 32
    mlp_ratio: int = 4
    ls_init_value: float = 1e-5
    partition_split_32: int = 2
    partition_size: tuple[int, int] | None = None
    fpn_depth: float = 0.67
    fpn_in_stages: tuple[int, int, int] = (2, 3, 4)
    depthwise: bool = False
    num_classes: int = NUM_SYNTHETIC_CLASSES
    fusion_init: str = "paper"

    def __post_init__(self) -> None:
        if self.embed_dim < 1 or self.input_channels < 1 or self.num_classes < 1:
            raise ValueError(f"ModelConfig: embed_dim, input_channels, num_classes must be >= 1 ({self})")
        if len(self.dim_multiplier) != 4 or len(self.num_blocks) != 4:
            raise ValueError("ModelConfig: dim_multiplier and num_blocks need 4 entries (4 stages)")
        if self.partition_split_32 not in (1, 2, 4):
            raise ValueError(f"ModelConfig: partition_split_32 must be 1, 2 or 4, got {self.partition_split_32}")
        if self.stem_patch_size not in (2, 4, 8):
            raise ValueError(f"ModelConfig: stem_patch_size must be 2, 4 or 8, got {self.stem_patch_size}")
        for d in self.stage_dims:
            if d % self.dim_head:
                raise ValueError(f"ModelConfig: stage dim {d} not a multiple of dim_head {self.dim_head}")
        if self.fusion_init not in ("paper", "gate"):
            raise ValueError(f"ModelConfig: fusion_init must be 'paper' or 'gate', got {self.fusion_init!r}")
        stages = self.fpn_in_stages
        if not isinstance(stages, (tuple, list)) or not all(type(v) is int for v in stages) \
                or tuple(stages) not in FPN_IN_STAGES:
            raise ValueError(f"ModelConfig: fpn_in_stages must be one of {', '.join(map(str, FPN_IN_STAGES))}, "
                             f"got {stages!r}")
        object.__setattr__(self, "fpn_in_stages", tuple(stages))

    def to_dict(self) -> dict:
        """Plain-typed fields (lists for tuples), as stored in checkpoints (`model_info["config"]`)."""
        return {f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
                for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        """Inverse of `to_dict`; unknown keys are a ValueError naming them, missing ones take the defaults (a
        checkpoint without ``partition_split_32`` gets 2)."""
        known = {f.name for f in dataclasses.fields(cls)}
        extra = sorted(set(d) - known)
        if extra:
            raise ValueError(f"ModelConfig: unknown fields {extra}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})

    @property
    def stage_dims(self) -> tuple[int, ...]:
        return tuple(self.embed_dim * m for m in self.dim_multiplier)

    @property
    def strides(self) -> tuple[int, ...]:
        """Stride (input px per feature px) of each of the 4 stages: 4, 8, 16, 32 with the default stem (also where
        fewer are built: the stride-32 one sets `input_size_multiple`)."""
        s = self.stem_patch_size
        return (s, 2 * s, 4 * s, 8 * s)

    @property
    def num_stages(self) -> int:
        """Encoder stages built and run: up to the last one the PAFPN reads (4 by default, 3 for (1, 2, 3))."""
        return max(self.fpn_in_stages)

    @property
    def level_strides(self) -> tuple[int, ...]:
        """Stride (input px per feature px) of each pyramid level, finest first: 8, 16, 32 by default."""
        return tuple(self.strides[s - 1] for s in self.fpn_in_stages)

    @property
    def level_channels(self) -> tuple[int, ...]:
        """Channels of each pyramid level (= of its encoder stage): 2E, 4E, 8E by default, E, 2E, 4E for (1, 2, 3)."""
        return tuple(self.stage_dims[s - 1] for s in self.fpn_in_stages)

    @property
    def head_width(self) -> int:
        """Hidden channels of the YOLOX head, RVT's rule on the stage-4 dim whichever levels it reads: 256·8E/1024."""
        return int(256 * self.stage_dims[3] / 1024)

    @property
    def input_size_multiple(self) -> int:
        """H and W are padded (bottom/right, zeros) to a multiple of this (px) before the encoder: the stride-32
        grid times the partition, whichever stages are built (every built stage's map then divides into it)."""
        if self.partition_size is None:
            return self.strides[3] * self.partition_split_32
        ph, pw = self.partition_size
        return self.strides[3] * _lcm(ph, pw)


def _lcm(a: int, b: int) -> int:
    import math
    return a * b // math.gcd(a, b)


#: size presets (num_classes is set by `build_model`)
MODEL_SIZES: dict[str, ModelConfig] = {
    "nano": ModelConfig(embed_dim=16, dim_head=16, fpn_depth=0.33),
    "tiny": ModelConfig(embed_dim=32, dim_head=32, fpn_depth=0.33),
    "small": ModelConfig(embed_dim=48, dim_head=24, fpn_depth=0.33),
    "base": ModelConfig(embed_dim=64, dim_head=32, fpn_depth=0.67),
}


def get_config(size: str, num_classes: int = NUM_SYNTHETIC_CLASSES, **overrides) -> ModelConfig:
    """The preset `size` with `num_classes` and any field overrides (ValueError on an unknown name)."""
    if size not in MODEL_SIZES:
        raise ValueError(f"unknown model size {size!r}; choose from {sorted(MODEL_SIZES)}")
    return dataclasses.replace(MODEL_SIZES[size], num_classes=num_classes, **overrides)
