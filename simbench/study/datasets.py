"""Study datasets: the 1×–4× training/validation set and the paired test set, made once per config hash — by
`simbench generate` (``source="generate"``) or recorded as pursuit rollouts (``source="rollouts"``,
`simbench.envs.rollouts`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from chronofuse.units import ms_to_us
from simbench.generate import generate_dataset
from simbench.generate.config import make_config, parse_resolution
from simbench.study.presets import DataSpec, StudyPreset


def dataset_dir(root: Path, preset: StudyPreset, part: str, speeds: tuple[float, ...]) -> Path:
    """``ROOT/<part>-<hash>``: the hash covers the data spec and the speeds, so a changed config never reuses."""
    tag = "-".join(f"{k:g}" for k in speeds)
    return Path(root) / f"{part}-{preset.digest(part)}-s{tag}"


def _spec(preset: StudyPreset, part: str) -> DataSpec:
    return preset.train_data if part == "train" else preset.test_data


def rollout_config(preset: StudyPreset, part: str, speeds: tuple[float, ...]) -> Any:
    """The `simbench.envs.rollouts.RolloutConfig` of one dataset of a ``rollouts`` preset: `DataSpec.sequences`
    episodes per speed of at most `DataSpec.duration_s` s, the oracle delayed by the preset's Δ."""
    from simbench.envs.rollouts import RolloutConfig

    spec, r = _spec(preset, part), preset.rollout
    width, height = parse_resolution(preset.resolution)
    return RolloutConfig(episodes=spec.sequences, speeds=tuple(float(k) for k in speeds), width=width,
                         height=height, duration_s=spec.duration_s, seed=spec.seed,
                         horizon_us=ms_to_us(preset.horizon_ms), noise=r.noise, noise_tau_s=r.noise_tau_s,
                         splits=spec.splits, dvs=preset.dvs, scene=preset.scene, substeps=r.substeps)


def ensure_dataset(root: Path, preset: StudyPreset, part: str, speeds: tuple[float, ...],
                   progress: bool = True) -> tuple[Path, dict]:
    """Make (or resume / reuse) one study dataset; returns its folder and ``dataset.json`` record."""
    out = dataset_dir(root, preset, part, speeds)
    if preset.source == "rollouts":
        from simbench.envs.rollouts import record_rollouts

        return out, record_rollouts(rollout_config(preset, part, speeds), out, workers=preset.workers,
                                    progress=progress)
    spec = _spec(preset, part)
    cfg = make_config(scene=preset.scene, speeds=speeds, sequences=spec.sequences, duration_s=spec.duration_s,
                      splits=spec.splits, resolution=preset.resolution, seed=spec.seed, dvs=preset.dvs,
                      label_hz=preset.label_hz)
    record = generate_dataset(cfg, out, workers=preset.workers, progress=progress)
    return out, record
