"""`simbench generate`: speed-scaled synthetic event datasets — deterministic, resumable, parallel, Ray-ready.

    from simbench.generate import GenerateConfig, generate_dataset
    cfg = GenerateConfig(scene="mixed", speeds=(1, 2), sequences=4, duration_us=2_000_000, width=320, height=240)
    record = generate_dataset(cfg.validate(), "data/mixed", workers=2)   # returns the dataset.json record

Modules: `config` (dataclass + validation), `plan` (names, seeds, splits, jobs), `pipeline` (one sequence),
`backends` (serial / spawn pool / Ray), `dataset` (resume, locking, dataset.json), `diskspace` (estimate + check).
"""

from simbench.generate.config import (
                                      DVS_PRESETS,
                                      SPLIT_NAMES,
                                      GenerateConfig,
                                      format_speed,
                                      make_config,
                                      parse_resolution,
                                      speed_dirname,
)
from simbench.generate.dataset import generate_dataset
from simbench.generate.plan import SequenceJob, plan_jobs, sequence_seeds

__all__ = ["DVS_PRESETS", "SPLIT_NAMES", "GenerateConfig", "SequenceJob", "format_speed", "generate_dataset",
           "make_config", "parse_resolution", "plan_jobs", "sequence_seeds", "speed_dirname"]
