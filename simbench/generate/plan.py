"""Job planning: sequence names, seeds, split assignment and the (sequence, speed) job list.

Seeds come from ``numpy.random.SeedSequence(entropy=seed, spawn_key=(index, stream))``: the scene seed and the DVS
seed of a sequence depend only on the dataset seed and the sequence index — never on the speed, the worker count or
the job order — so ``seq_0007`` is the same scene at every speed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simbench.generate.config import SPLIT_NAMES, GenerateConfig, format_speed, speed_dirname

#: SeedSequence spawn-key streams
_SCENE_STREAM, _DVS_STREAM, _SPLIT_STREAM = 0, 1, 2


def sequence_name(index: int) -> str:
    """``seq_0000``-style name of sequence `index`."""
    return f"seq_{index:04d}"


def sequence_seeds(seed: int, index: int) -> dict[str, int]:
    """Scene and DVS seeds (uint32 values as int) of sequence `index` of a dataset with seed `seed`."""
    def draw(stream: int) -> int:
        return int(np.random.SeedSequence(entropy=int(seed), spawn_key=(int(index), stream)).generate_state(1)[0])
    return {"scene": draw(_SCENE_STREAM), "dvs": draw(_DVS_STREAM)}


def split_counts(n: int, fractions: tuple[float, ...]) -> list[int]:
    """Largest-remainder rounding of ``n * fractions`` to integers summing to `n` (ties go to the earlier split)."""
    raw = np.asarray(fractions, dtype=np.float64) * n
    counts = np.floor(raw + 1e-9).astype(int)
    rem = raw - counts
    order = sorted(range(len(fractions)), key=lambda i: (-round(rem[i], 9), i))
    for i in order[: n - int(counts.sum())]:
        counts[i] += 1
    return [int(c) for c in counts]


def assign_splits(n: int, fractions: tuple[float, ...], seed: int) -> list[str]:
    """Split name of each of `n` sequences: counts by `split_counts`, order by a seeded permutation."""
    counts = split_counts(n, fractions)
    labels = np.repeat(np.arange(len(counts)), counts)
    rng = np.random.default_rng(np.random.SeedSequence(entropy=int(seed), spawn_key=(_SPLIT_STREAM,)))
    labels = labels[rng.permutation(n)]
    return [SPLIT_NAMES[i] for i in labels]


@dataclass(frozen=True)
class SequenceJob:
    """One (sequence, speed) unit of work: render, simulate events, write one sequence folder.

    Attributes:
        index: sequence index; name: ``seq_XXXX``; split: train/val/test.
        speed: multiplier k; speed_name: ``speed_<k>x`` folder name.
        scene_seed, dvs_seed: derived seeds (same for every speed).
        rel_dir: folder relative to the dataset root, e.g. ``speed_2x/train/seq_0003``.
        config: the dataset config (as dict, so the job pickles cheaply for process pools and Ray).
    """

    index: int
    name: str
    split: str
    speed: float
    speed_name: str
    scene_seed: int
    dvs_seed: int
    rel_dir: str
    config: dict

    @property
    def duration_us(self) -> int:
        return int(self.config["duration_us"])


def plan_jobs(config: GenerateConfig) -> list[SequenceJob]:
    """All jobs of a dataset, ordered by sequence index then speed (deterministic)."""
    splits = assign_splits(config.sequences, config.splits, config.seed)
    cfg = config.to_dict()
    jobs = []
    for i in range(config.sequences):
        seeds = sequence_seeds(config.seed, i)
        for k in config.speeds:
            rel = Path(speed_dirname(k)) / splits[i] / sequence_name(i)
            jobs.append(SequenceJob(index=i, name=sequence_name(i), split=splits[i], speed=float(k),
                                    speed_name=speed_dirname(k), scene_seed=seeds["scene"], dvs_seed=seeds["dvs"],
                                    rel_dir=rel.as_posix(), config=cfg))
    return jobs


__all__ = ["SequenceJob", "assign_splits", "format_speed", "plan_jobs", "sequence_name", "sequence_seeds",
           "split_counts"]
