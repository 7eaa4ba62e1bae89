"""Opening the sequences of a dataset (any registered format) as a `SequenceSet` of step grids."""

from __future__ import annotations

from pathlib import Path

from chronofuse.data.config import DataConfig
from chronofuse.data.windows import HistogramCache, SequenceSteps
from chronofuse.datasets import Sequence, find_sequences, load_sequence
from chronofuse.errors import InputError


def dataset_roots(data_dir: str | Path, split: str | None = "train", speeds: list[str] | None = None) -> list[Path]:
    """Folders to search for sequences.

    With `speeds` (e.g. ``["1", "2"]``): ``DATA/speed_<k>x/<split>`` for each k (simbench layout). Without: if
    ``DATA/speed_*x`` folders exist, all of them (``/<split>``); else ``DATA/<split>`` if it exists, else ``DATA``.
    """
    root = Path(data_dir)
    if not root.exists():
        raise InputError(f"{root}: data folder not found")
    if speeds:
        roots = []
        for k in speeds:
            d = root / f"speed_{k}x"
            d = d / split if split else d
            if not d.is_dir():
                raise InputError(f"{d}: not found (speed {k}x, split {split!r})")
            roots.append(d)
        return roots
    speed_dirs = sorted(p for p in root.glob("speed_*x") if p.is_dir())
    if speed_dirs:
        roots = [d / split if split else d for d in speed_dirs]
        roots = [d for d in roots if d.is_dir()]
        if not roots:
            raise InputError(f"{root}: no speed_*x/{split} folders")
        return roots
    if split and (root / split).is_dir():
        return [root / split]
    return [root]


def open_sequences(data_dir: str | Path, format: str = "simbench", split: str | None = "train",
                   speeds: list[str] | None = None) -> list[Sequence]:
    """Every sequence of `split` (and `speeds`) below `data_dir`, through `chronofuse.datasets.load_sequence`."""
    paths: list[Path] = []
    for r in dataset_roots(data_dir, split, speeds):
        paths += find_sequences(r, format=format)
    if not paths:
        raise InputError(f"{data_dir}: no {format} sequences found (split {split!r})")
    return [load_sequence(p, format=format) for p in paths]


class SequenceSet:
    """The step grids of a list of sequences sharing one sensor size, with the process's bounded histogram cache
    (`HistogramCache.for_process`: ``cfg.cache_mb`` bounds all the sets a process opens together).

    Sequence ids are the positions in `sequences`.
    """

    def __init__(self, sequences: list[Sequence], cfg: DataConfig) -> None:
        cfg.validate()
        if not sequences:
            raise InputError("no sequences")
        sizes = {(int(s.height), int(s.width)) for s in sequences}
        if len(sizes) != 1:
            raise InputError(f"sequences have different sensor sizes {sorted(sizes)}; train on one sensor size")
        (self.height, self.width), = sizes
        self.cfg = cfg
        # the process's one cache of this bound (shared with the process's other sets, e.g. training + validation)
        self.cache = HistogramCache.for_process(int(cfg.cache_mb * 2**20)) if cfg.cache_mb > 0 else None
        ns = self.cache.namespace() if self.cache is not None else 0
        self.steps = [SequenceSteps(s, cfg, key=i, cache=self.cache, cache_ns=ns) for i, s in enumerate(sequences)]
        if all(len(s) == 0 for s in self.steps):
            raise InputError(f"every sequence is shorter than the first step t_0 = {cfg.t0_us} µs")

    def __len__(self) -> int:
        return len(self.steps)

    def __getitem__(self, i: int) -> SequenceSteps:
        return self.steps[i]

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.steps]

    def num_classes(self) -> int:
        """Number of classes: the longest class-name list, or the largest class id + 1."""
        n = max((len(s.seq.class_names) for s in self.steps), default=0)
        for s in self.steps:
            if s.seq.labels.size:
                n = max(n, int(s.seq.labels["class_id"].max()) + 1)
        return max(n, 1)

    def close(self) -> None:
        for s in self.steps:
            s.seq.close()
