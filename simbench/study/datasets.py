"""Study datasets: the 1×–4× training/validation set and the paired test set, generated once per config hash."""

from __future__ import annotations

from pathlib import Path

from simbench.generate import generate_dataset
from simbench.generate.config import make_config
from simbench.study.presets import DataSpec, StudyPreset


def dataset_dir(root: Path, preset: StudyPreset, part: str, speeds: tuple[float, ...]) -> Path:
    """``ROOT/<part>-<hash>``: the hash covers the data spec and the speeds, so a changed config never reuses."""
    tag = "-".join(f"{k:g}" for k in speeds)
    return Path(root) / f"{part}-{preset.digest(part)}-s{tag}"


def ensure_dataset(root: Path, preset: StudyPreset, part: str, speeds: tuple[float, ...],
                   progress: bool = True) -> tuple[Path, dict]:
    """Generate (or resume / reuse) one study dataset; returns its folder and ``dataset.json`` record."""
    spec: DataSpec = preset.train_data if part == "train" else preset.test_data
    cfg = make_config(scene=preset.scene, speeds=speeds, sequences=spec.sequences, duration_s=spec.duration_s,
                      splits=spec.splits, resolution=preset.resolution, seed=spec.seed, dvs=preset.dvs,
                      label_hz=preset.label_hz)
    out = dataset_dir(root, preset, part, speeds)
    record = generate_dataset(cfg, out, workers=preset.workers, progress=progress)
    return out, record
