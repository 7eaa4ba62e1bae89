"""The paper's motion-speed robustness study on synthetic data (`simbench robustness`)."""

from simbench.study.presets import PRESETS, DataSpec, StudyPreset, get_preset
from simbench.study.runner import run_study

__all__ = ["PRESETS", "DataSpec", "StudyPreset", "get_preset", "run_study"]
