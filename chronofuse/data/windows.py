"""Per-sequence step grid, windows and targets.

`SequenceSteps` turns one `chronofuse.datasets.Sequence` into steps k = 0..K−1 with
observation time t_k = t_0 + k·stride (< duration), input X_k = stacked histogram of the events in
(t_k − T_win, t_k] — read as ``seq.read_events(t_k − T_win + 1, t_k + 1)`` since `read_events` is [t0, t1) on
integer µs — and the label-time indices of the observation target Y(t_k) and the future target Y(t_k + Δ).
X_k depends only on events with t ≤ t_k (causal by construction).

With `DataConfig.future_labels` set, the future targets come from that per-sequence file instead of the
sequence's labels (e.g. boxes of t_k + Δ re-projected into the camera of t_k): its rows are looked up at t_k + Δ
like the labels, with the same tolerance and the same frame times (a frame time without rows in the file is an
empty target). The observation targets stay the sequence's labels.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np

from chronofuse.data.config import DataConfig
from chronofuse.data.targets import LabelIndex
from chronofuse.datasets import Sequence
from chronofuse.errors import InputError
from chronofuse.io import load_labels
from chronofuse.representations import stacked_histogram


def step_times(duration_us: int, cfg: DataConfig) -> np.ndarray:
    """Observation times t_k (int64 µs) of a sequence lasting `duration_us`: t_0 + k·stride < duration_us."""
    t0, stride = cfg.t0_us, int(cfg.stride_us)
    if duration_us <= t0:
        return np.zeros(0, dtype=np.int64)
    n = (int(duration_us) - 1 - t0) // stride + 1
    return t0 + stride * np.arange(n, dtype=np.int64)


class HistogramCache:
    """Byte-bounded LRU cache of uint8 histograms keyed by (namespace, sequence key, step).

    `for_process(max_bytes)` gives the process's one cache of that bound, which every `SequenceSet` of the process
    shares (each under its own namespace), so ``DataConfig.cache_mb`` bounds a process's histograms however many
    sets it opens (a training run's training and validation sets, the runs a worker trains one after the other)."""

    _process: dict[int, HistogramCache] = {}

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = int(max_bytes)
        self._d: OrderedDict[tuple, np.ndarray] = OrderedDict()
        self.nbytes = 0
        self.hits = self.misses = 0
        self._namespaces = 0

    @classmethod
    def for_process(cls, max_bytes: int) -> HistogramCache:
        """The process-wide cache bounded by `max_bytes` (created on first use)."""
        c = cls._process.get(int(max_bytes))
        if c is None:
            c = cls._process[int(max_bytes)] = cls(int(max_bytes))
        return c

    def namespace(self) -> int:
        """A namespace no other user of this cache has: the first part of the keys of one `SequenceSet`."""
        self._namespaces += 1
        return self._namespaces

    def get(self, key: tuple) -> np.ndarray | None:
        v = self._d.get(key)
        if v is None:
            self.misses += 1
            return None
        self._d.move_to_end(key)
        self.hits += 1
        return v

    def put(self, key: tuple, value: np.ndarray) -> None:
        if value.nbytes > self.max_bytes or key in self._d:
            return
        self._d[key] = value
        self.nbytes += value.nbytes
        while self.nbytes > self.max_bytes:
            _, old = self._d.popitem(last=False)
            self.nbytes -= old.nbytes


class SequenceSteps:
    """Steps, windows and targets of one sequence.

    Args:
        seq: the sequence (read only through its `read_events` / `labels`).
        cfg: data configuration.
        key: identifier used as cache key and reported as the sequence id.
        cache: optional shared `HistogramCache`; cache_ns: this sequence's set's namespace in it
            (`HistogramCache.namespace`).
    """

    def __init__(self, seq: Sequence, cfg: DataConfig, key: int = 0, cache: HistogramCache | None = None,
                 cache_ns: int = 0) -> None:
        self.seq, self.cfg, self.key, self.cache, self.cache_ns = seq, cfg, key, cache, int(cache_ns)
        self._stored: bool | None = None      # histogram-only layout (RVT's): decided on first use
        self.height, self.width = int(seq.height), int(seq.width)
        self.t = step_times(int(seq.duration_us), cfg)
        self.labels = LabelIndex(seq.labels, cfg.label_tolerance_us, default_tolerance_us=int(cfg.stride_us) // 2,
                                 frame_times=seq.label_times)
        self.obs_index = self.labels.nearest(self.t) if self.t.size else np.zeros(0, np.int64)
        #: the future-labels file's rows (`DataConfig.future_labels`), None when the future targets are the labels
        self.future_labels = _future_labels(seq, cfg)
        self.fut_labels = self.labels if self.future_labels is None else LabelIndex(
            self.future_labels, self.labels.tolerance_us, frame_times=seq.label_times)
        self.fut_index = self.fut_labels.nearest(self.t + int(cfg.horizon_us)) if self.t.size \
            else np.zeros(0, np.int64)

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def name(self) -> str:
        return self.seq.name

    def window_bounds(self, k: int) -> tuple[int, int]:
        """[t0, t1) µs passed to `read_events` for step k: (t_k − T_win + 1, t_k + 1)."""
        tk = int(self.t[k])
        return tk - int(self.cfg.window_us) + 1, tk + 1

    def events(self, k: int) -> np.ndarray:
        """Events of step k: t in (t_k − T_win, t_k]."""
        return self.seq.read_events(*self.window_bounds(k))

    def histogram(self, k: int) -> np.ndarray:
        """X_k: (2·nbins, H, W) uint8 stacked histogram (read-only if cached).

        Layouts that store histograms instead of events (RVT's preprocessed datasets, `--format rvt`) give their
        latest stored histogram ending at or before t_k (`histogram_at`), when its window and bins are the
        configuration's; otherwise InputError."""
        ck = (self.cache_ns, self.key, int(k))
        if self.cache is not None:
            v = self.cache.get(ck)
            if v is not None:
                return v
        if self._stored is None:
            self._stored = _stored_histograms(self.seq, self.cfg)
        if self._stored:
            h = np.asarray(self.seq.histogram_at(int(self.t[k])))   # type: ignore[attr-defined]
        else:
            h = stacked_histogram(self.events(k), self.height, self.width, self.cfg.nbins, self.cfg.count_cutoff)
        if self.cache is not None:
            h.setflags(write=False)
            self.cache.put(ck, h)
        return h

    def obs_targets(self, k: int) -> np.ndarray:
        """(N, 5) observation targets Y(t_k) (empty if none)."""
        return self.labels.targets(int(self.obs_index[k]))

    def fut_targets(self, k: int) -> np.ndarray:
        """(N, 5) future targets Y(t_k + Δ) (empty if none)."""
        return self.fut_labels.targets(int(self.fut_index[k]))

    def valid(self, k: int, future: bool) -> bool:
        idx = self.fut_index if future else self.obs_index
        return bool(idx[k] >= 0)


def _future_labels(seq: Sequence, cfg: DataConfig) -> np.ndarray | None:
    """The rows of `seq`'s future-labels file (`DataConfig.future_labels`), None when off; InputError naming the
    sequence when it has no such file."""
    name = cfg.future_labels_file
    if name is None:
        return None
    path = None if seq.path is None else Path(seq.path) / name
    if path is None or not path.is_file():
        raise InputError(f"{seq.name}: no future-labels file {name} in its folder (data config future_labels)")
    return load_labels(path)


def _stored_histograms(seq: Sequence, cfg: DataConfig) -> bool:
    """True for a sequence without events that stores histograms of `cfg`'s window and bins; InputError when its
    histograms are of another window or bin count."""
    meta = getattr(seq, "meta", None) or {}
    if meta.get("events_available", True) or not callable(getattr(seq, "histogram_at", None)):
        return False
    dt, nbins = int(meta.get("dt_us", -1)), int(meta.get("nbins", -1))
    if dt != int(cfg.window_us) or nbins != int(cfg.nbins):
        raise InputError(f"{seq.name}: stored histograms cover {dt} µs in {nbins} bins, the model's data config "
                         f"wants a {int(cfg.window_us)} µs window in {int(cfg.nbins)} bins")
    return True

