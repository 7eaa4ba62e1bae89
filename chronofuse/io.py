"""Event and label formats, and the `events.h5` reader/writer (docs/CONTRACTS.md "Events", "Labels",
"Dataset layout").

Events are tonic-style structured arrays ``EVENT_DTYPE`` = (t µs int64, x px uint16, y px uint16, p uint8 ∈ {0, 1}).
Boxes are Prophesee/RVT ``BBOX_DTYPE`` arrays (t µs, top-left x, y, w, h in px, class_id, track_id, confidence).

``events.h5`` layout::

    /events/t (int64, µs)  /events/x (uint16)  /events/y (uint16)  /events/p (uint8)
    /events/height, /events/width      scalar int datasets
    /ms_to_idx (uint64)                DSEC definition: t[ms_to_idx[m]] >= m*1000 > t[ms_to_idx[m]-1]

All event datasets are chunked and Blosc-compressed (hdf5plugin), so files open with ``import h5py, hdf5plugin``.
`EventsWriter` appends in chunks (a long sequence never sits whole in memory) to a temporary name and renames on
success; `EventsReader.read(t0, t1)` reads ``t0 <= t < t1`` through ``ms_to_idx`` plus a bisection of one slice,
i.e. O(log n) without loading the file.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import h5py
import hdf5plugin
import numpy as np

from chronofuse.errors import InputError
from chronofuse.fileio import atomic_path

__all__ = ["BBOX_DTYPE", "CHUNK_EVENTS", "EVENT_DTYPE", "EventsReader", "EventsWriter", "WindowReads", "empty_events",
           "load_labels", "make_events", "ms_to_idx_from_times", "read_events", "save_labels", "validate_boxes",
           "validate_events", "write_events"]

EVENT_DTYPE = np.dtype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1")])
#: Prophesee's box dtype (explicit offsets, 4 trailing pad bytes: itemsize 40, as in RVT and the Gen1/Gen4 toolbox)
BBOX_DTYPE = np.dtype({"names": ["t", "x", "y", "w", "h", "class_id", "track_id", "class_confidence"],
                       "formats": ["<i8", "<f4", "<f4", "<f4", "<f4", "<u4", "<u4", "<f4"],
                       "offsets": [0, 8, 12, 16, 20, 24, 28, 32], "itemsize": 40})
assert BBOX_DTYPE.itemsize == 40

#: number of events per HDF5 chunk (and per internal write buffer flush)
CHUNK_EVENTS = 1 << 16
_FIELDS = ("t", "x", "y", "p")


def _blosc() -> Any:
    return hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE)


def empty_events(n: int = 0) -> np.ndarray:
    """An `EVENT_DTYPE` array of length `n` (zeros)."""
    return np.zeros(n, dtype=EVENT_DTYPE)


def make_events(t: Any, x: Any, y: Any, p: Any) -> np.ndarray:
    """Build an `EVENT_DTYPE` array from four columns (t µs, x px, y px, p ∈ {0,1})."""
    t = np.asarray(t)
    ev = np.empty(t.shape[0], dtype=EVENT_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["p"] = t, x, y, p
    return ev


def validate_events(ev: np.ndarray, height: int | None = None, width: int | None = None,
                    what: str = "events") -> np.ndarray:
    """Check dtype, time order and coordinate range; return `ev`. Raises `InputError` naming the problem."""
    if not isinstance(ev, np.ndarray) or ev.dtype != EVENT_DTYPE:
        raise InputError(f"{what}: expected EVENT_DTYPE {EVENT_DTYPE.descr}, got "
                         f"{getattr(ev, 'dtype', type(ev).__name__)}")
    if ev.ndim != 1:
        raise InputError(f"{what}: expected a 1-D array, got shape {ev.shape}")
    if ev.size:
        t = ev["t"]
        if t[0] < 0:
            raise InputError(f"{what}: negative timestamp {int(t[0])} µs")
        bad = np.flatnonzero(np.diff(t) < 0)
        if bad.size:
            i = int(bad[0])
            raise InputError(f"{what}: timestamps not monotonic at index {i + 1} ({int(t[i])} -> {int(t[i + 1])} µs)")
        if ev["p"].max() > 1:
            raise InputError(f"{what}: polarity must be 0 or 1, found {int(ev['p'].max())}")
        if width is not None and ev["x"].max() >= width:
            raise InputError(f"{what}: x={int(ev['x'].max())} outside width {width}")
        if height is not None and ev["y"].max() >= height:
            raise InputError(f"{what}: y={int(ev['y'].max())} outside height {height}")
    return ev


def ms_to_idx_from_times(t: np.ndarray, n_ms: int) -> np.ndarray:
    """DSEC ``ms_to_idx`` for sorted times `t` (µs): entry m = first index with ``t >= m*1000``, m in [0, n_ms)."""
    return np.searchsorted(t, np.arange(n_ms, dtype=np.int64) * 1000, side="left").astype(np.uint64)


def save_labels(path: str | os.PathLike, boxes: np.ndarray) -> None:
    """Save `BBOX_DTYPE` boxes (sorted by t) as ``labels.npy``, atomically."""
    boxes = validate_boxes(boxes)
    # copy field by field into zeros: the dtype's 4 padding bytes are otherwise whatever np.empty/fancy indexing
    # left there, and the same boxes would not give the same file bytes
    clean = np.zeros(boxes.shape, BBOX_DTYPE)
    for name in BBOX_DTYPE.names:
        clean[name] = boxes[name]
    tmp = atomic_path(Path(path))
    try:
        with open(tmp, "wb") as f:
            np.save(f, clean, allow_pickle=False)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def validate_boxes(boxes: np.ndarray, what: str = "labels") -> np.ndarray:
    """Check that `boxes` is a 1-D `BBOX_DTYPE` array sorted by t with finite, non-negative sizes."""
    if not isinstance(boxes, np.ndarray) or boxes.dtype != BBOX_DTYPE:
        raise InputError(f"{what}: expected BBOX_DTYPE, got {getattr(boxes, 'dtype', type(boxes).__name__)}")
    if boxes.ndim != 1:
        raise InputError(f"{what}: expected a 1-D array, got shape {boxes.shape}")
    if boxes.size:
        if np.any(np.diff(boxes["t"]) < 0):
            raise InputError(f"{what}: boxes not sorted by t")
        for f in ("x", "y", "w", "h"):
            if not np.all(np.isfinite(boxes[f])):
                raise InputError(f"{what}: non-finite values in field {f!r}")
        if np.any(boxes["w"] < 0) or np.any(boxes["h"] < 0):
            raise InputError(f"{what}: negative box width or height")
    return boxes


def load_labels(path: str | os.PathLike) -> np.ndarray:
    """Load ``labels.npy`` (`BBOX_DTYPE`); raises `InputError` for a missing, corrupt or wrongly typed file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: labels file not found")
    try:
        boxes = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise InputError(f"{path}: cannot read labels ({type(exc).__name__}: {exc})") from None
    return validate_boxes(boxes, what=str(path))


class EventsWriter:
    """Chunked, append-only writer of ``events.h5`` (written to a temporary name, renamed by `close`).

    Args:
        path: final file path.
        height, width: sensor size in px.
        chunk_events: HDF5 chunk length (events).

    Use as a context manager; an exception inside the ``with`` block deletes the temporary file and leaves any
    existing file at `path` untouched::

        with EventsWriter(path, 240, 320) as w:
            w.append(events)           # EVENT_DTYPE, t non-decreasing across calls
            w.close(duration_us=...)   # optional explicit close: sets ms_to_idx length
    """

    def __init__(self, path: str | os.PathLike, height: int, width: int, chunk_events: int = CHUNK_EVENTS) -> None:
        if int(height) <= 0 or int(width) <= 0:
            raise InputError(f"sensor size must be positive, got {width}x{height}")
        if int(width) > 65535 or int(height) > 65535:
            raise InputError(f"sensor size {width}x{height} does not fit uint16 coordinates")
        self.path = Path(path)
        self.height, self.width = int(height), int(width)
        self._tmp = atomic_path(self.path)
        self._f = h5py.File(self._tmp, "w")
        g = self._f.create_group("events")
        self._ds = {}
        for name in _FIELDS:
            self._ds[name] = g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=EVENT_DTYPE[name],
                                              chunks=(int(chunk_events),), **_blosc())
        g.create_dataset("height", data=np.int64(self.height))
        g.create_dataset("width", data=np.int64(self.width))
        self._n = 0
        self._last_t = -1
        self._ms: list[np.ndarray] = []  # finalized ms_to_idx pieces
        self._next_ms = 0
        self._closed = False

    @property
    def num_events(self) -> int:
        """Events written so far."""
        return self._n

    def append(self, ev: np.ndarray) -> None:
        """Append events (EVENT_DTYPE, sorted, not earlier than the last appended event)."""
        if self._closed:
            raise RuntimeError("EventsWriter is closed")
        validate_events(ev, self.height, self.width)
        if ev.size == 0:
            return
        if int(ev["t"][0]) < self._last_t:
            raise InputError(f"events: appended t={int(ev['t'][0])} µs precedes last written t={self._last_t} µs")
        n0, n1 = self._n, self._n + ev.size
        for name in _FIELDS:
            ds = self._ds[name]
            ds.resize((n1,))
            ds[n0:n1] = ev[name]
        # every ms boundary m*1000 <= last t is now final: its first index lies within written data
        t = ev["t"]
        last = int(t[-1])
        m_end = last // 1000 + 1
        if m_end > self._next_ms:
            ms = np.arange(self._next_ms, m_end, dtype=np.int64) * 1000
            self._ms.append((n0 + np.searchsorted(t, ms, side="left")).astype(np.uint64))
            self._next_ms = m_end
        self._n, self._last_t = n1, last

    def close(self, duration_us: int | None = None) -> Path:
        """Finish the file and rename it to `path`. `duration_us` extends ``ms_to_idx`` to cover the sequence."""
        if self._closed:
            return self.path
        try:
            end = self._last_t if duration_us is None else max(int(duration_us), self._last_t)
            m_end = max(end, 0) // 1000 + 1
            if m_end > self._next_ms:
                self._ms.append(np.full(m_end - self._next_ms, self._n, dtype=np.uint64))
                self._next_ms = m_end
            ms = np.concatenate(self._ms) if self._ms else np.zeros(0, np.uint64)
            self._f.create_dataset("ms_to_idx", data=ms, **_blosc())
            if duration_us is not None:
                self._f.attrs["duration_us"] = int(duration_us)
            self._f.close()
            os.replace(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise
        self._closed = True
        return self.path

    def abort(self) -> None:
        """Discard the temporary file (nothing is written at `path`)."""
        self._closed = True
        try:
            self._f.close()
        except Exception:
            pass
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "EventsWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_events(path: str | os.PathLike, events: np.ndarray, height: int, width: int,
                 duration_us: int | None = None) -> Path:
    """Write a whole event array to ``events.h5`` (atomically)."""
    with EventsWriter(path, height, width) as w:
        for i in range(0, len(events), CHUNK_EVENTS * 16):
            w.append(events[i:i + CHUNK_EVENTS * 16])
        return w.close(duration_us)


class WindowReads:
    """Mixin: `read(t0_us, t1_us)` for event readers that provide `index_of(t_us)` (first index with t >= t_us)
    and `read_index(i0, i1)` (EVENT_DTYPE events by index)."""

    def index_of(self, t_us: int) -> int:  # pragma: no cover - provided by the reader
        raise NotImplementedError

    def read_index(self, i0: int, i1: int) -> np.ndarray:  # pragma: no cover - provided by the reader
        raise NotImplementedError

    def read(self, t0_us: int, t1_us: int) -> np.ndarray:
        """Events with ``t0_us <= t < t1_us`` (`EVENT_DTYPE`, sorted)."""
        if t1_us <= t0_us:
            return empty_events()
        return self.read_index(self.index_of(t0_us), self.index_of(t1_us))


class EventsReader(WindowReads):
    """Lazy reader of ``events.h5`` (also RVT/Gen4-style files with ``/events/{t,x,y,p}``).

    `read(t0_us, t1_us)` returns `EVENT_DTYPE` events with ``t0 <= t < t1`` in O(log n) reads. Raises `InputError`
    for a missing, truncated, corrupt or malformed file.
    """

    def __init__(self, path: str | os.PathLike, height: int | None = None, width: int | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"{self.path}: events file not found")
        try:
            self._f = h5py.File(self.path, "r")
        except OSError as exc:
            raise InputError(f"{self.path}: cannot open as HDF5 (truncated or corrupt?): {exc}") from None
        g = self._f.get("events")
        missing = [name for name in _FIELDS if g is None or name not in g]
        if missing:
            self._f.close()
            raise InputError(f"{self.path}: missing dataset /events/{missing[0]}")
        self._ds = {name: g[name] for name in _FIELDS}
        lens = {name: ds.shape[0] for name, ds in self._ds.items()}
        if len(set(lens.values())) != 1:
            self._f.close()
            raise InputError(f"{self.path}: /events datasets have different lengths {lens}")
        for name, ds in self._ds.items():
            if ds.dtype.kind not in "iu":
                self._f.close()
                raise InputError(f"{self.path}: /events/{name} has non-integer dtype {ds.dtype}")
        self.num_events = lens["t"]
        self.height = int(g["height"][()]) if "height" in g else height
        self.width = int(g["width"][()]) if "width" in g else width
        if self.height is None or self.width is None:
            self._f.close()
            raise InputError(f"{self.path}: sensor size missing (no /events/height|width and none given)")
        self._ms = None
        if "ms_to_idx" in self._f:
            try:
                self._ms = self._f["ms_to_idx"][()].astype(np.int64)
            except OSError as exc:
                self._f.close()
                raise InputError(f"{self.path}: cannot read /ms_to_idx (corrupt?): {exc}") from None
        self._t_cache: dict[int, int] = {}

    # -- time bounds ----------------------------------------------------------------------------------------
    def _t_at(self, i: int) -> int:
        v = self._t_cache.get(i)
        if v is None:
            try:
                v = int(self._ds["t"][i])
            except OSError as exc:
                raise InputError(f"{self.path}: cannot read /events/t (corrupt or truncated?): {exc}") from None
            self._t_cache[i] = v
        return v

    @property
    def t_first(self) -> int:
        """Timestamp of the first event (µs), or 0 for an empty file."""
        return self._t_at(0) if self.num_events else 0

    @property
    def t_last(self) -> int:
        """Timestamp of the last event (µs), or 0 for an empty file."""
        return self._t_at(self.num_events - 1) if self.num_events else 0

    @property
    def duration_us(self) -> int:
        """Sequence duration (µs): the ``duration_us`` attribute if written, else the last event time + 1."""
        d = self._f.attrs.get("duration_us")
        return int(d) if d is not None else (self.t_last + 1 if self.num_events else 0)

    def index_of(self, t_us: int) -> int:
        """First event index with ``t >= t_us`` (bisection; uses ms_to_idx to narrow the range)."""
        n = self.num_events
        if n == 0:
            return 0
        lo, hi = 0, n
        if self._ms is not None and self._ms.size:
            m = int(t_us) // 1000
            if m < 0:
                return 0
            if m < self._ms.size:
                lo = int(self._ms[m])
            else:
                lo = int(self._ms[-1])
            if m + 1 < self._ms.size:
                hi = int(self._ms[m + 1])
        lo, hi = min(lo, n), min(max(hi, lo), n)
        if hi - lo > 4096:  # bisect over single reads first
            while hi - lo > 4096:
                mid = (lo + hi) // 2
                if self._t_at(mid) < t_us:
                    lo = mid + 1
                else:
                    hi = mid
        try:
            t = self._ds["t"][lo:hi]
        except OSError as exc:
            raise InputError(f"{self.path}: cannot read /events/t (corrupt or truncated?): {exc}") from None
        return lo + int(np.searchsorted(t, t_us, side="left"))

    def read_index(self, i0: int, i1: int) -> np.ndarray:
        """Events ``[i0, i1)`` by index, as `EVENT_DTYPE`."""
        i0, i1 = max(0, int(i0)), min(self.num_events, int(i1))
        out = np.empty(max(i1 - i0, 0), dtype=EVENT_DTYPE)
        if out.size:
            try:
                for name in _FIELDS:
                    out[name] = self._ds[name][i0:i1]
            except OSError as exc:
                raise InputError(f"{self.path}: cannot read events (corrupt or truncated?): {exc}") from None
        return out

    def read_all(self) -> np.ndarray:
        """All events (loads the whole file: for small files and tests)."""
        return self.read_index(0, self.num_events)

    @property
    def ms_to_idx(self) -> np.ndarray | None:
        """The stored ``ms_to_idx`` (int64) or None."""
        return self._ms

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> "EventsReader":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_events(path: str | os.PathLike, t0_us: int | None = None, t1_us: int | None = None) -> np.ndarray:
    """Read events from ``events.h5`` (all, or the window ``[t0_us, t1_us)``)."""
    with EventsReader(path) as r:
        if t0_us is None and t1_us is None:
            return r.read_all()
        return r.read(0 if t0_us is None else t0_us, np.iinfo(np.int64).max if t1_us is None else t1_us)
