"""ChronoFuse training: the loop (`train`) of a `chronofuse.runconfig.TrainConfig`, RVT's AdamW + OneCycle recipe,
atomic checkpoints (`chronofuse.checkpoint`) with bit-exact resume, CSV logs, DDP under torchrun.

    from chronofuse.runconfig import TrainConfig
    from chronofuse.train import train
    res = train(TrainConfig(data_dir="data/", variant="chronofuse", size="nano", steps=2000), out="runs/x")
"""

from chronofuse.train.checkpoint import load_matching_weights
from chronofuse.train.csvlog import COLUMNS, CSVLog, read_log
from chronofuse.train.loop import TrainResult, train
from chronofuse.train.steps import batch_loss, run_steps
from chronofuse.train.validation import validate, validation_sap

__all__ = ["COLUMNS", "CSVLog", "TrainResult", "batch_loss", "load_matching_weights", "read_log", "run_steps", "train",
           "validate", "validation_sap"]
