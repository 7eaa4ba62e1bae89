"""Presets of the motion-speed robustness study (`simbench robustness`).

A preset fixes everything that defines a study run: the synthetic data (scene, resolution, sequences, durations,
seeds), the training budget (same for every model) and the evaluation (horizon Δ). Its `digest()` names the
datasets it generates, so reruns reuse them.

- ``quick``: evaluation only, with the checkpoints shipped in ``results/robustness/checkpoints`` (trained by
  ``full``); generates the paired speed-scaled test set (identical to ``full``'s) — the README's main job.
- ``full``: generates the 1×–4× training/validation set and the test set, trains every model with the same budget,
  evaluates; resumable; sized for ≤ 2 h of training + evaluation on a 2-core CPU machine (two training processes at
  one torch thread each).
- ``gpu``: the same study at a larger sensor and model with more steps, for one CUDA GPU (``--device cuda``).
- ``toy``: a few seconds end to end, for tests.
- ``intercept``: the same machinery on pursuit rollouts (``source="rollouts"``, `simbench.envs.rollouts`): the
  detectors of the interception benchmark, trained on the closed loop's own flying camera (384×288 px, 25° lens)
  from the main study's shipped 30° RVT weights (`INTERCEPT_INITS`), on random 192×192 crops (the comment above
  its entry says how its sizes were chosen);
  ``intercept-toy``: the same at toy size, for tests.

The study scene (``scenes/study.yaml``) holds drones and birds seen through a 20° lens at 192×128 px: on the 1×
training set the longer box side is 14 / 25 / 37 px at the 10th / 50th / 90th percentile (1 % under 8 px), so
every object spans at least one cell of the detector's 8-px stride, and the box centre moves 0.06 box sides over Δ
at the median at 1× (drones hover; P90 0.40; at 4× 0.10 / 1.00). `simbench inspect` prints both distributions
(results/robustness/data.md). The lens was chosen by a probe at equal compute (results/robustness/recipe/size: a 20°
lens doubled the zero-delay validation sAP of a 30° one).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from chronofuse.errors import InputError
from chronofuse.units import DEFAULT_PERIOD_US
from simbench.generate.config import parse_resolution
from simbench.generate.pipeline import GENERATION

#: Δ, window and stride of the study (ms): the label period, 33,333 µs
PERIOD_MS = DEFAULT_PERIOD_US / 1000
#: where a preset's data comes from: ``generate`` = `simbench generate` on `StudyPreset.scene`, ``rollouts`` =
#: `simbench intercept-rollouts` (PN pursuit episodes of `Intercept-v0` recorded from the interceptor's camera)
SOURCES = ("generate", "rollouts")
#: what each run of the study hands on (to its fine-tunes and to the evaluation): ``best`` = its checkpoint of
#: highest validation sAP (`chronofuse.train` with ``select="val_sAP"``), ``last`` = its final weights
KEEP_RULES = ("best", "last")


@dataclass(frozen=True)
class DataSpec:
    """One `simbench generate` run (units: s, px, Hz)."""

    sequences: int
    duration_s: float
    splits: tuple[float, float, float]
    seed: int


@dataclass(frozen=True)
class RolloutSpec:
    """The pursuit of a ``rollouts`` preset (`simbench.envs.rollouts.RolloutConfig`): OU exploration noise on the
    PN command (standard deviation `noise` × a_max, correlation time `noise_tau_s` s) and DVS frames per 33 ms
    step (`substeps`). The oracle's delay is the preset's Δ (`StudyPreset.horizon_ms`)."""

    noise: float = 0.3
    noise_tau_s: float = 0.3
    substeps: int = 8


@dataclass(frozen=True)
class StudyPreset:
    """A study configuration.

    Attributes:
        source: where the data comes from (`SOURCES`); ``rollouts`` records `DataSpec.sequences` pursuit episodes
            per speed (`DataSpec.duration_s`: the episode time limit) with `rollout`; `label_hz` is then the env's
            step rate (one label per 33.333 ms step) and not used.
        rollout: the pursuit of a ``rollouts`` preset (`RolloutSpec`).
        models: names of the trained models (`simbench.study.models.MODELS`, `EXTRA_MODELS`; empty: all of `MODELS`);
            all but the `EXTRA_MODELS` ones are scored.
        ckpt_names: file name of each model's shipped checkpoint in the checkpoint folder (default ``<model>.pt``).
        pretrain_init_1x, pretrain_init_mix: checkpoints the shared initialisations start from (None: from
            scratch): a file name in `simbench.resources.checkpoints_dir()` (the main study's shipped slim
            checkpoints) or a path; its sha256 names the runs folder and is recorded in ``results.json``.
        scene: scene name (``scenes/<name>.yaml``).
        resolution: ``WxH`` of the sensor (px).
        dvs: DVS preset (clean / noisy / realistic).
        label_hz: ground-truth rate (Hz).
        train_data: the training/validation set (generated at every study speed).
        test_data: the paired test set (every study speed; the same scenes at each speed).
        size: model size (`chronofuse.models`).
        pretrain_steps: steps of a shared RVT run on observation targets that initialises the models (the paper
            fine-tunes ChronoFuse from pretrained RVT): one on 1× data for the ``*_1x`` models, one on the mixed
            speeds for the ``*_mix`` models; steps: each model's own fine-tuning steps; with batch_size × seq_len
            they make the budget, the same for every model (pretrain_steps + steps). The split follows the measured
            curves: a fine-tune's validation sAP stops rising within 100–200 steps (``results/robustness/recipe``),
            the initialisation's validation loss was still falling at 3,000 steps; so most of the budget goes to
            the initialisations: 3,500 + 300, sized for ≤ 2 h of training + evaluation on a 2-core CPU (two
            one-thread processes at ≈ 0.9–1.1 s a step each).
        lr: peak lr of the from-scratch pretraining; finetune_lr: peak lr of every fine-tune (lower: the weights
            are already trained); fusion_lr_mult: lr multiple of the fusion module's new layers in fine-tunes.
        pct_start: warmup fraction of every run (linear warmup, then linear decay; `chronofuse.train.optim`).
        train_crop: ``WxH`` (px): every run trains on random crops of this size (`chronofuse.train.TrainConfig`
            ``train_crop``: one position per clip and per streamed sequence), validation and evaluation see whole
            frames; None (default): whole frames. Both sides must be multiples of the model's input size multiple
            (64 px) and fit in `resolution`.
        partition_size: a fixed RVT attention partition (ph, pw) in feature px for every run's model
            (`chronofuse.train.TrainConfig.partition_size`), so runs trained on crops attend over the same
            partitions on whole frames; None (default): RVT's rule (the partition grows with the input size).
        threads: torch CPU threads per training/inference process (1: on a 2-core machine two one-thread
            processes train twice as fast as one two-thread process, and do not collapse under load).
        train_workers: training / prediction processes run at once (the independent models in parallel).
        cache_mb: histogram cache per training process (MiB); large enough to hold its training windows.
        device: torch device of training and inference (cpu | cuda | auto).
        bootstrap: resamples of the test sequences for the 95 % confidence intervals (0 = none).
        horizon_ms, window_ms, stride_ms: Δ, window length, stride (ms); the label period (33.333).
        val_sap_every, val_sap_every_finetune: steps between validation-sAP evaluations (``val_sAP`` in each
            run's log.csv) of the shared initialisations and of the fine-tunes.
        keep: the checkpoint rule, fixed before a run (`KEEP_RULES`): ``best`` hands on each run's checkpoint of
            highest validation sAP, ``last`` its final weights.
        fusion_init, fusion_warmup_steps: the fusion module's initialisation (``paper`` | ``gate``) for the
            residual ChronoFuse models, and the fine-tune's first steps that train only the fusion module
            (`chronofuse.train.TrainConfig`).
        no_past_rows: score the ``<model>@no-past`` rows (the fusion diagnostic; three more prediction passes).
        nms_ious, score_cuts: the evaluation settings tried on the 1× validation split when training (the pair of
            highest mean validation sAP over the six models at Δ is used on the test set and shipped in
            ``eval.json``); without training, the shipped choice, else the first of each.
        workers: generation processes.
        train_speeds_mix: speeds of the mixed training set.
        kalman_grid: Kalman settings searched on validation predictions of rvt_1x.
    """

    name: str
    source: str = "generate"
    rollout: RolloutSpec = RolloutSpec()
    models: tuple[str, ...] = ()
    ckpt_names: dict[str, str] = field(default_factory=dict, hash=False, compare=False)
    pretrain_init_1x: str | None = None
    pretrain_init_mix: str | None = None
    scene: str = "study"
    resolution: str = "192x128"
    dvs: str = "realistic"
    label_hz: float = 30.0
    train_data: DataSpec = DataSpec(32, 3.0, (0.85, 0.15, 0.0), 1)
    test_data: DataSpec = DataSpec(10, 3.0, (0.0, 0.0, 1.0), 1000)
    size: str = "nano"
    pretrain_steps: int = 3500
    steps: int = 300
    batch_size: int = 8
    seq_len: int = 4
    lr: float | None = 2e-3
    finetune_lr: float = 5e-4
    fusion_lr_mult: float = 10.0
    pct_start: float = 0.05
    train_crop: str | None = None
    partition_size: tuple[int, int] | None = None
    horizon_ms: float = PERIOD_MS
    window_ms: float = PERIOD_MS
    stride_ms: float = PERIOD_MS
    val_sap_every: int = 500
    val_sap_every_finetune: int = 100
    keep: str = "best"
    fusion_init: str = "paper"
    fusion_warmup_steps: int = 0
    no_past_rows: bool = True
    nms_ious: tuple[float, ...] = (0.45, 0.65)
    score_cuts: tuple[float, ...] = (0.01, 0.001)
    workers: int = 2
    threads: int | None = 1
    train_workers: int = 2
    cache_mb: float = 6144.0
    device: str = "cpu"
    bootstrap: int = 1000
    train_speeds_mix: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0)
    val_batches: int = 20
    kalman_grid: dict[str, tuple[float, ...]] = field(default_factory=dict, hash=False, compare=False)
    needs_training: bool = True

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise InputError(f"preset {self.name!r}: source must be one of {', '.join(SOURCES)}, got {self.source!r}")
        if self.keep not in KEEP_RULES:
            raise InputError(f"preset {self.name!r}: keep must be one of {', '.join(KEEP_RULES)}, got {self.keep!r}")
        if not self.nms_ious or not self.score_cuts:
            raise InputError(f"preset {self.name!r}: nms_ious and score_cuts need at least one value each")
        crop = self.train_crop_hw
        if crop is not None:
            width, height = parse_resolution(self.resolution)
            if crop[0] > height or crop[1] > width:
                raise InputError(f"preset {self.name!r}: train_crop {self.train_crop} does not fit in "
                                 f"{self.resolution}")
            multiple = self.input_size_multiple
            if crop[0] % multiple or crop[1] % multiple:
                raise InputError(f"preset {self.name!r}: train_crop {self.train_crop}: width and height must be "
                                 f"multiples of {multiple} px (the input size multiple of its models)")

    @property
    def input_size_multiple(self) -> int:
        """The input size multiple (px) of the preset's models (`chronofuse.models.ModelConfig`, with the partition
        every run trains with): what `train_crop` must be a multiple of."""
        from chronofuse.models import get_config
        from chronofuse.runconfig import TrainConfig

        over = TrainConfig(data_dir="", partition_size=self.partition_size).model_overrides()
        return int(get_config(self.size, **over).input_size_multiple)

    @property
    def train_crop_hw(self) -> tuple[int, int] | None:
        """`train_crop` as (height, width) px (`chronofuse.train.TrainConfig.train_crop`), None for whole frames."""
        if self.train_crop is None:
            return None
        w, h = parse_resolution(self.train_crop)
        return h, w

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def ckpt_file(self, model: str) -> str:
        """File name of `model`'s checkpoint in a checkpoint folder (`ckpt_names`, default ``<model>.pt``)."""
        return self.ckpt_names.get(model, f"{model}.pt")

    def digest(self, part: str) -> str:
        """Short hash of what defines the dataset `part` ("train" or "test"), the scene file's content and the
        generator generation included (an edited scene or another generation is other data); for rollouts also
        the pursuit and the scenario's defaults
        (`simbench.envs.intercept_scenario.InterceptScenario`, the interceptor's limits), so a retuned scenario is
        other data."""
        spec = self.train_data if part == "train" else self.test_data
        from simbench.scenes import load_scene

        key: dict[str, Any] = {"scene": self.scene, "scene_config": load_scene(self.scene).to_dict(),
                               "resolution": self.resolution, "dvs": self.dvs,
                               "label_hz": self.label_hz, "spec": dataclasses.asdict(spec), "part": part,
                               "generation": GENERATION}
        if self.source == "rollouts":
            from simbench.envs.intercept_scenario import InterceptScenario
            from simbench.envs.intercept_world import A_MAX_MPS2, V_MAX_MPS

            del key["label_hz"]
            key.update(source=self.source, rollout=dataclasses.asdict(self.rollout), horizon_ms=self.horizon_ms,
                       scenario=InterceptScenario().to_dict(), interceptor=[V_MAX_MPS, A_MAX_MPS2])
        return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]


#: the interception benchmark's detectors (`simbench intercept-bench`): the study's four main models and ChronoFuse_1x
#: on the rollouts' ego-stabilised future targets (trained and shipped for the ``chronofuse-stab`` agent, not scored:
#: `simbench.study.models.EXTRA_MODELS`), each shipped under the name ``intercept-bench --ckpt-dir`` looks for
#: (RVT_Mix as ``rvt-mix.pt``, which the bench does not use)
INTERCEPT_MODELS = ("rvt_1x", "chronofuse_1x", "rvt_mix", "chronofuse_mix", "chronofuse-stab_1x")
INTERCEPT_CKPT_NAMES = {"rvt_1x": "rvt.pt", "chronofuse_1x": "chronofuse.pt", "rvt_mix": "rvt-mix.pt",
                        "chronofuse_mix": "chronofuse-mix.pt", "chronofuse-stab_1x": "chronofuse-stab.pt"}
#: the initialisations of the intercept preset (files of `simbench.resources.checkpoints_dir()`): the main study's
#: RVT_1x and RVT_Mix as trained on its 30-degree lens, shipped beside the study's current models so that the
#: interception detectors' record (results/intercept-detectors) reruns from the weights it started from
INTERCEPT_INITS = ("rvt_1x-lens30.pt", "rvt_mix-lens30.pt")
# The intercept preset's sizes, chosen for rollouts + training <= 2 h 30 min on a 2-core AMD Zen 1 at 2.0 GHz (two
# one-thread processes; measurements, commands and the arithmetic in docs/STUDY.md, "The intercept preset"): the
# runs train on random 192x192 crops of the 384x288 frames (train_crop; the target sits near the image centre, which
# every 192x192 crop holds) and validate and evaluate on whole frames. A nano training step (batch 8 x 4 windows)
# takes 2.9 s (RVT) / 3.1 s (ChronoFuse) on crops against 7.8 s / 9.2 s on whole frames (2.7x / 3.0x); a causal
# inference step 0.18-0.20 s; one episode index at all four speeds takes about 125 s of one worker to record (1x
# 14 s, 4x 50 s). So: 20 training + 8 test episodes per speed (about 29 min with 2 workers), 1,000-step
# initialisations from the main study's rvt_1x / rvt_mix (about 51 / 65 min; validation sAP once, at the end: it
# costs about 6 min on the mixed-speed validation split), 200-step fine-tunes with validation sAP at steps 100 and
# 200 (about 39 min more for the four; the fifth, ChronoFuse on the ego-stabilised targets, about 14 min, runs on
# the process that would otherwise wait for the last mixed fine-tune), 6 validation-loss batches: about 2 h 14 min
# (2 h 28 min with 20 % slower steps). On whole frames the same recipe would need about 4 h 18 min. The attention
# partition is fixed at 2 x 2 feature px (partition_size): RVT's rule would give 3 x 3 on the crops and 5 x 6 on
# the padded whole frames, so the models would attend over partitions at inference that they never trained on (the
# main study's 192x128 models trained on 2 x 3). Memory: a 384x288 histogram is 2.2 MB, so the 6 GiB cache of the
# main study holds only ~2,800 of the mixed set's ~11,000 windows, and a mixed fine-tune measured 14.2 GB resident
# (one process; its training and validation sets then had a 6 GiB cache each); two of them at once ran out of the
# 24 GB. The intercept preset bounds each process's one cache (chronofuse.data.HistogramCache.for_process) at
# 2 GiB: a miss recomputes a histogram (~5 ms; at most 32 a step against ~1.7 s a step).
_INTERCEPT = dict(source="rollouts", scene="intercept", resolution="384x288", dvs="clean", models=INTERCEPT_MODELS,
                  ckpt_names=INTERCEPT_CKPT_NAMES, pretrain_init_1x=INTERCEPT_INITS[0],
                  pretrain_init_mix=INTERCEPT_INITS[1],
                  no_past_rows=False, train_crop="192x192", partition_size=(2, 2))

PRESETS: dict[str, StudyPreset] = {
    "full": StudyPreset(name="full"),
    # the first 4 of full's 10 test sequences (per-sequence seeds derive from (seed, index)): ≤ 10 min from nothing
    # without the @no-past rows (a third of its prediction work; the full record has them)
    "quick": StudyPreset(name="quick", needs_training=False, test_data=DataSpec(4, 3.0, (0.0, 0.0, 1.0), 1000),
                         no_past_rows=False),
    "gpu": StudyPreset(name="gpu", resolution="384x256", size="tiny", pretrain_steps=20000, steps=5000,
                       train_data=DataSpec(64, 5.0, (0.85, 0.15, 0.0), 1),
                       test_data=DataSpec(16, 5.0, (0.0, 0.0, 1.0), 1000),
                       batch_size=16, seq_len=5, threads=None, train_workers=1, device="cuda", cache_mb=16384.0),
    "toy": StudyPreset(name="toy", resolution="64x48", dvs="clean", label_hz=30.0,
                       train_data=DataSpec(2, 0.4, (0.5, 0.5, 0.0), 1), test_data=DataSpec(1, 0.4, (0.0, 0.0, 1.0), 7),
                       pretrain_steps=2, steps=2, batch_size=2, seq_len=2, workers=1, val_batches=1, cache_mb=64.0,
                       bootstrap=20, val_sap_every=1, val_sap_every_finetune=1),
    # the sizes: see the comment above _INTERCEPT; episodes run to capture, crash or 8 s (the benchmark's limit)
    "intercept": StudyPreset(name="intercept", **_INTERCEPT, cache_mb=2048.0,
                             train_data=DataSpec(20, 8.0, (0.85, 0.15, 0.0), 1),
                             test_data=DataSpec(8, 8.0, (0.0, 0.0, 1.0), 1000), pretrain_steps=1000, steps=200,
                             lr=1e-3, val_batches=6, val_sap_every=1000, val_sap_every_finetune=100),
    "intercept-toy": StudyPreset(name="intercept-toy", **_INTERCEPT | dict(resolution="256x192", train_crop="128x128"),
                                 rollout=RolloutSpec(substeps=2), train_data=DataSpec(2, 0.3, (0.5, 0.5, 0.0), 1),
                                 test_data=DataSpec(1, 0.3, (0.0, 0.0, 1.0), 7), pretrain_steps=2, steps=2,
                                 batch_size=2, seq_len=2, workers=1, val_batches=1, cache_mb=64.0, bootstrap=20,
                                 val_sap_every=1, val_sap_every_finetune=1),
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
