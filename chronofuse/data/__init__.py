"""ChronoFuse data pipeline: sequences (any `chronofuse.datasets` format) → step grid t_k → stacked histograms
X_k of the events in (t_k − T_win, t_k] → observation targets Y(t_k) and future targets Y(t_k + Δ) → streaming
iteration and RVT's mixed (stream + random-clip) batching with clip-consistent augmentation.

    from chronofuse.data import DataConfig, SequenceSet, open_sequences, MixedBatcher, stream_batches
    cfg = DataConfig(window_us=33333, stride_us=33333, horizon_us=33333)
    seqs = SequenceSet(open_sequences("data/", format="simbench", split="train"), cfg)
    batcher = MixedBatcher(seqs, batch_size=8, seq_len=5, future=True, seed=0)
    batch = batcher.next_batch()     # Batch: x (L, B, 20, Hp, Wp) uint8, targets [L][B] (N, 5), flags (L, B)
"""

from chronofuse.data.augment import AugmentParams, apply_to_frames, apply_to_targets, sample_params
from chronofuse.data.batching import Batch, MixedBatcher, stream_batches
from chronofuse.data.config import AugmentConfig, DataConfig
from chronofuse.data.sequences import SequenceSet, dataset_roots, open_sequences
from chronofuse.data.targets import LabelIndex, boxes_to_targets
from chronofuse.data.windows import HistogramCache, SequenceSteps, step_times

__all__ = ["AugmentConfig", "AugmentParams", "Batch", "DataConfig", "HistogramCache", "LabelIndex", "MixedBatcher",
           "SequenceSet", "SequenceSteps", "apply_to_frames", "apply_to_targets", "boxes_to_targets", "dataset_roots",
           "open_sequences", "sample_params", "step_times", "stream_batches"]
