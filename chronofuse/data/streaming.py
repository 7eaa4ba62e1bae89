"""Streaming over sequences step by step (evaluation order: every step of every sequence, in time order)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np
import torch

from chronofuse.data.sequences import SequenceSet


@dataclass
class StepSample:
    """One step k of one sequence.

    x: (2·nbins, H, W) uint8 X_k (unpadded); obs_targets / fut_targets: (N, 5) float32 [class, cx, cy, w, h] px,
    Y(t_k) and Y(t_k + Δ); obs_valid / fut_valid: whether a label time lies within tolerance of t_k / t_k + Δ;
    is_first: k == 0; t_us: t_k (µs); seq_id: index in the `SequenceSet`; k: step index.
    """

    x: torch.Tensor
    obs_targets: torch.Tensor
    fut_targets: torch.Tensor
    obs_valid: bool
    fut_valid: bool
    is_first: bool
    t_us: int
    seq_id: int
    k: int


class StreamingDataset(torch.utils.data.IterableDataset):
    """Iterates over `sequences` (a `SequenceSet`), yielding a `StepSample` per step, sequence after sequence.

    `indices` restricts/reorders the sequences (e.g. a DDP rank's share).
    """

    def __init__(self, sequences: SequenceSet, indices: list[int] | None = None) -> None:
        self.sequences = sequences
        self.indices = list(range(len(sequences))) if indices is None else list(indices)

    def __iter__(self) -> Iterator[StepSample]:
        for i in self.indices:
            yield from iter_sequence(self.sequences, i)


def iter_sequence(sequences: SequenceSet, i: int) -> Iterator[StepSample]:
    """The steps of sequence `i`."""
    s = sequences[i]
    for k in range(len(s)):
        yield StepSample(x=torch.from_numpy(np.array(s.histogram(k))),
                         obs_targets=torch.from_numpy(s.obs_targets(k)),
                         fut_targets=torch.from_numpy(s.fut_targets(k)),
                         obs_valid=s.valid(k, future=False), fut_valid=s.valid(k, future=True),
                         is_first=k == 0, t_us=int(s.t[k]), seq_id=i, k=k)
