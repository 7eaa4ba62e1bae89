"""The 1 Mpx / Gen4 automotive detection dataset (Prophesee, Perot et al. NeurIPS 2020), 1280×720.

A sequence is one events file with its boxes beside it (the release: ``{train,val,test}/<seq>_td.dat`` or
``<seq>_td.h5``, and ``<seq>_bbox.npy``; RVT's ``preprocess_dataset.py`` reads ``<stem>bbox.npy`` beside
``<stem>td.h5``, and ``<stem>td.dat.h5`` for Gen1)::

    <seq>_td.dat | <seq>_td.h5 | <seq>_td.dat.h5     events
    <seq>_bbox.npy                                   boxes (Prophesee box dtype)

* ``.dat`` (Prophesee DAT v2): header lines starting with ``%`` (``% Height 720``, ``% Width 1280``, ...), then one
  byte event type and one byte event size (8), then 8-byte little-endian records ``t`` (u4, µs) and a packed
  ``i4`` v with ``x = v & 0x3FFF``, ``y = (v & 0x0FFFC000) >> 14``, ``p = (v >> 28) & 1``. Read through
  ``np.memmap``: a window read bisects the time column (O(log n) pages), nothing else is loaded.
* ``.h5``: ``/events/{x,y,p,t}`` (Blosc via hdf5plugin), optional ``/events/height|width`` (default 1280×720),
  read lazily. Polarity -1/1 or 0/1 is mapped to 0/1 (RVT: ``np.clip(p, 0)``).
* ``_bbox.npy``: `BBOX_DTYPE`; older files name the fields ``ts`` and ``confidence`` — both are accepted.

Event times in these files are "typically not sorted everywhere" (RVT, ``scripts/genx/preprocess_dataset.py``,
``H5Reader.time``): RVT replaces each time that goes back by the running maximum. ``time_order="clamp"`` (the
default) does the same: on first open the time column is scanned once, in chunks, and the corrected indices are
kept in a small cache file (`chronofuse.datasets.cache`); ``seq.meta["time_regressions"]`` counts them and
``chronofuse datasets check`` reports them. ``time_order="strict"`` raises `InputError` at the first regression
(``check --strict-time``); ``"as-is"`` skips the scan and trusts the file.

Classes: the files use 7 ids (0 pedestrian, 1 two-wheeler, 2 car, 3 truck, 4 bus, 5 traffic sign, 6 traffic light);
the official mAP (and RVT) uses the first 3, so by default boxes of ids >= 3 are dropped (``keep_classes``).
Evaluation filters are the presets of `chronofuse.datasets.filters` (``filters="rvt-gen4"`` — the paper's —,
``"psee-toolbox"`` or ``"none"``); ``seq.meta["eval_filter"]`` always holds the ``rvt-gen4`` thresholds at the
sequence's resolution. ``downsample=True`` halves the sensor (x//2, y//2, boxes /2, 640×360) as RVT does for Gen4.
Suggested windows: 50 ms (``seq.meta["window_us"]``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.datasets.base import IndexedSequence
from chronofuse.datasets.cache import cache_file
from chronofuse.datasets.filters import DEFAULT_EVAL_FILTER, FILTER_PRESETS, get_filter
from chronofuse.errors import InputError
from chronofuse.fileio import atomic_path
from chronofuse.io import BBOX_DTYPE, EVENT_DTYPE, EventsReader, WindowReads, empty_events, validate_boxes

#: all 7 Gen4 label ids, in order
ALL_CLASS_NAMES = ["pedestrian", "two-wheeler", "car", "truck", "bus", "traffic sign", "traffic light"]
#: the 3 classes of the official evaluation
CLASS_NAMES = ALL_CLASS_NAMES[:3]
HEIGHT, WIDTH = 720, 1280
WINDOW_US = 50_000
#: ``time_order`` values (module docstring)
TIME_ORDERS = ("clamp", "strict", "as-is")
#: events per chunk of the time-order scan
TIME_SCAN_CHUNK = 1 << 22

_DAT_RECORD = np.dtype([("t", "<u4"), ("v", "<i4")])
_EVENT_SUFFIXES = ("_td.dat.h5", "_td.dat", "_td.h5", ".dat", ".h5")


# -- boxes ------------------------------------------------------------------------------------------------------
def to_bbox_dtype(arr: np.ndarray, what: str = "labels") -> np.ndarray:
    """Convert a Prophesee/RVT box array (fields ``t``|``ts``, x, y, w, h, class_id, optional track_id,
    ``class_confidence``|``confidence``) to `BBOX_DTYPE`, stably sorted by t."""
    names = getattr(getattr(arr, "dtype", None), "names", None)
    if not isinstance(arr, np.ndarray) or names is None or arr.ndim != 1:
        raise InputError(f"{what}: expected a 1-D structured box array, got "
                         f"{getattr(arr, 'dtype', type(arr).__name__)} {getattr(arr, 'shape', '')}")
    tname = "t" if "t" in names else "ts" if "ts" in names else None
    missing = [n for n in ("x", "y", "w", "h", "class_id") if n not in names]
    if tname is None or missing:
        raise InputError(f"{what}: box array lacks field(s) {['t|ts'] if tname is None else missing} "
                         f"(has {list(names)})")
    out = np.zeros(arr.size, dtype=BBOX_DTYPE)
    out["t"] = arr[tname]
    for f in ("x", "y", "w", "h", "class_id"):
        out[f] = arr[f]
    if "track_id" in names:
        out["track_id"] = arr["track_id"]
    conf = "class_confidence" if "class_confidence" in names else "confidence" if "confidence" in names else None
    out["class_confidence"] = arr[conf] if conf else 1.0
    if out.size and np.any(np.diff(out["t"]) < 0):
        out = out[np.argsort(out["t"], kind="stable")]
    return validate_boxes(out, what=what)


def load_boxes_npy(path: Path) -> np.ndarray:
    """Load a ``_bbox.npy`` file (either dtype) as `BBOX_DTYPE`."""
    if not path.is_file():
        raise InputError(f"{path}: boxes file not found")
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise InputError(f"{path}: cannot read boxes ({type(exc).__name__}: {exc})") from None
    return to_bbox_dtype(arr, what=str(path))


# -- .dat -------------------------------------------------------------------------------------------------------
def bisect_left(col: np.ndarray, value: float, lo: int = 0, hi: int | None = None) -> int:
    """First index in sorted `col[lo:hi]` with ``col[i] >= value``, touching O(log n) elements of `col`.

    `np.searchsorted` copies a non-contiguous (memory-mapped, strided) array whole; this bisects with scalar
    reads down to 4096 elements, then searches that slice.
    """
    hi = col.shape[0] if hi is None else hi
    while hi - lo > 4096:
        mid = (lo + hi) // 2
        if col[mid] < value:
            lo = mid + 1
        else:
            hi = mid
    return lo + int(np.searchsorted(np.ascontiguousarray(col[lo:hi]), value, side="left"))


def read_dat_header(path: Path) -> tuple[dict[str, str], int, int, int]:
    """Parse a DAT header: returns (key -> value, offset of the first record, event type, event size)."""
    header: dict[str, str] = {}
    with open(path, "rb") as f:
        while True:
            pos = f.tell()
            first = f.read(1)
            if first != b"%":
                f.seek(pos)
                break
            line = f.readline()
            if not line.endswith(b"\n"):
                raise InputError(f"{path}: truncated DAT header")
            text = line.decode("latin-1").strip()
            key, _, value = text.partition(" ")
            if key:
                header[key] = value.strip()
        pair = f.read(2)
        if len(pair) < 2:
            raise InputError(f"{path}: truncated DAT file (no event type/size bytes after the header)")
        return header, f.tell(), pair[0], pair[1]


class DatReader(WindowReads):
    """Lazy reader of a Prophesee ``.dat`` CD file through ``np.memmap`` (see module docstring)."""

    def __init__(self, path: str | os.PathLike, height: int | None = None, width: int | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"{self.path}: events file not found")
        self.header, offset, ev_type, ev_size = read_dat_header(self.path)
        if ev_size != 8:
            raise InputError(f"{self.path}: unsupported DAT event size {ev_size} (expected 8 bytes; type {ev_type})")
        nbytes = self.path.stat().st_size - offset
        if nbytes % 8:
            raise InputError(f"{self.path}: truncated DAT file ({nbytes % 8} trailing bytes after "
                             f"{nbytes // 8} records)")
        self.num_events = nbytes // 8
        try:
            self.height = int(self.header.get("Height", height if height is not None else HEIGHT))
            self.width = int(self.header.get("Width", width if width is not None else WIDTH))
        except ValueError:
            raise InputError(f"{self.path}: bad Height/Width in DAT header") from None
        self._mm = (np.memmap(self.path, dtype=_DAT_RECORD, mode="r", offset=offset, shape=(self.num_events,))
                    if self.num_events else np.zeros(0, _DAT_RECORD))
        self._t = self._mm["t"]

    def index_of(self, t_us: int) -> int:
        """First record index with ``t >= t_us`` (bisection on the memory-mapped time column)."""
        t_us = int(t_us)
        if t_us > 0xFFFFFFFF:
            return self.num_events
        return bisect_left(self._t, max(t_us, 0))

    def read_index(self, i0: int, i1: int) -> np.ndarray:
        """Records ``[i0, i1)`` decoded to `EVENT_DTYPE`."""
        i0, i1 = max(0, int(i0)), min(self.num_events, int(i1))
        if i1 <= i0:
            return empty_events()
        rec = np.asarray(self._mm[i0:i1])
        v = rec["v"]
        ev = np.empty(rec.size, dtype=EVENT_DTYPE)
        ev["t"] = rec["t"]
        ev["x"] = v & 0x3FFF
        ev["y"] = (v & 0x0FFFC000) >> 14
        ev["p"] = (v >> 28) & 1
        return ev

    def t_slice(self, i0: int, i1: int) -> np.ndarray:
        """Raw times (µs, int64) of records ``[i0, i1)``."""
        return np.asarray(self._t[i0:i1]).astype(np.int64)

    @property
    def t_last(self) -> int:
        return int(self._t[-1]) if self.num_events else 0

    def close(self) -> None:
        mm = getattr(self._mm, "_mmap", None)
        self._t = self._mm = np.zeros(0, _DAT_RECORD)
        if mm is not None:
            mm.close()


class _H5Reader:
    """`EventsReader` with Gen4 defaults (1280×720 when the file has no size) and polarity mapped to 0/1."""

    def __init__(self, path: Path, height: int | None, width: int | None) -> None:
        self._r = EventsReader(path, height=height or HEIGHT, width=width or WIDTH)
        self.path, self.height, self.width, self.num_events = path, self._r.height, self._r.width, self._r.num_events

    @staticmethod
    def _fix(ev: np.ndarray) -> np.ndarray:
        ev["p"] = ev["p"] == 1  # -1 (read back as 255) or 0 -> 0, 1 -> 1
        return ev

    def read_index(self, i0: int, i1: int) -> np.ndarray:
        return self._fix(self._r.read_index(i0, i1))

    def read(self, t0_us: int, t1_us: int) -> np.ndarray:
        return self._fix(self._r.read(t0_us, t1_us))

    def t_slice(self, i0: int, i1: int) -> np.ndarray:
        """Raw times (µs, int64) of events ``[i0, i1)``."""
        try:
            return np.asarray(self._r._ds["t"][i0:i1]).astype(np.int64)
        except OSError as exc:
            raise InputError(f"{self.path}: cannot read /events/t (corrupt or truncated?): {exc}") from None

    @property
    def t_last(self) -> int:
        return self._r.t_last

    def close(self) -> None:
        self._r.close()


# -- time order (RVT's clamp) -----------------------------------------------------------------------------------
def scan_time_regressions(t_slice, num_events: int, chunk: int = TIME_SCAN_CHUNK,
                          strict_name: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Indices whose time (µs) is below the running maximum, and that maximum (the value RVT puts there).

    `t_slice(i0, i1)` returns raw int64 times; the column is read in chunks of `chunk` events. With
    `strict_name`, the first regression raises `InputError` naming it instead.
    """
    idx_parts, val_parts = [], []
    carry = None
    for i0 in range(0, num_events, chunk):
        t = t_slice(i0, min(num_events, i0 + chunk))
        run = np.maximum.accumulate(t)
        if carry is not None:
            np.maximum(run, carry, out=run)
        bad = np.flatnonzero(t < run)
        if bad.size:
            i = int(bad[0])
            if strict_name is not None:
                prev = int(run[i - 1]) if i else int(carry)
                raise InputError(f"{strict_name}: event time goes back at event {i0 + i} ({prev} -> {int(t[i])} µs); "
                                 f"RVT clamps such times (time_order='clamp', the default)")
            idx_parts.append(bad + i0)
            val_parts.append(run[bad])
        carry = run[-1] if run.size else carry
    if not idx_parts:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(idx_parts).astype(np.int64), np.concatenate(val_parts).astype(np.int64)


def _time_fixes(path: Path, reader, cache_dir: str | Path | None) -> tuple[np.ndarray, np.ndarray]:
    """`scan_time_regressions` of `reader`, cached beside the other derived files (a changed file is rescanned)."""
    target = cache_file(path, f"gen4-time-{_stem(path)}", ".npz", "clamp-v1", cache_dir)
    if target.is_file():
        try:
            with np.load(target, allow_pickle=False) as z:
                return z["idx"].astype(np.int64), z["val"].astype(np.int64)
        except Exception:
            pass
    idx, val = scan_time_regressions(reader.t_slice, reader.num_events)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = atomic_path(target)
        with open(tmp, "wb") as f:
            np.savez(f, idx=idx, val=val)
        os.replace(tmp, target)
    except OSError:  # an unwritable cache only costs a rescan next time
        pass
    return idx, val


class ClampedTimes(WindowReads):
    """A reader whose times are RVT-clamped (each time that goes back replaced by the running maximum, µs).

    Only the corrected indices are stored (`idx`, `val`); window reads bisect the corrected time column.
    """

    def __init__(self, reader, idx: np.ndarray, val: np.ndarray) -> None:
        self._r, self._idx, self._val = reader, idx, val
        self.num_events, self.height, self.width, self.path = reader.num_events, reader.height, reader.width, \
            reader.path

    def _fixed(self, i0: int, t: np.ndarray) -> np.ndarray:
        a, b = np.searchsorted(self._idx, [i0, i0 + t.size])
        if b > a:
            t[self._idx[a:b] - i0] = self._val[a:b]
        return t

    def _t_at(self, i: int) -> int:
        k = int(np.searchsorted(self._idx, i))
        if k < self._idx.size and self._idx[k] == i:
            return int(self._val[k])
        return int(self._r.t_slice(i, i + 1)[0])

    def index_of(self, t_us: int) -> int:
        """First index with corrected time >= `t_us` (bisection, O(log n) reads)."""
        lo, hi = 0, self.num_events
        while hi - lo > 4096:
            mid = (lo + hi) // 2
            if self._t_at(mid) < t_us:
                lo = mid + 1
            else:
                hi = mid
        return lo + int(np.searchsorted(self._fixed(lo, self._r.t_slice(lo, hi)), t_us, side="left"))

    def read_index(self, i0: int, i1: int) -> np.ndarray:
        i0, i1 = max(0, int(i0)), min(self.num_events, int(i1))
        ev = self._r.read_index(i0, i1)
        if ev.size and self._idx.size:
            t = ev["t"].astype(np.int64)
            ev["t"] = self._fixed(i0, t)
        return ev

    @property
    def t_last(self) -> int:
        return self._t_at(self.num_events - 1) if self.num_events else 0

    def close(self) -> None:
        self._r.close()


# -- sequences --------------------------------------------------------------------------------------------------
def _stem(path: Path) -> str:
    name = path.name
    for suf in _EVENT_SUFFIXES:
        if name.endswith(suf):
            return name[: -len(suf)]
    return path.stem


def _halve(ev: np.ndarray) -> np.ndarray:
    ev["x"] //= 2
    ev["y"] //= 2
    return ev


def _events_file(path: Path) -> Path:
    """The events file of `path` (itself, or the one sequence of a folder); `InputError` if none or several."""
    if path.is_dir():
        found = find_sequences(path)
        if len(found) != 1:
            raise InputError(f"{path}: expected one Gen4 events file (*_td.dat|*_td.h5 with *_bbox.npy), "
                             f"found {len(found)}")
        path = found[0]
    if not path.is_file():
        raise InputError(f"{path}: events file not found")
    return path


def _open_reader(path: Path, height: int | None, width: int | None) -> tuple[Any, str]:
    """(reader, source) of a ``.dat`` or ``.h5`` events file."""
    if path.suffix == ".dat":
        return DatReader(path, height, width), "dat"
    if path.suffix in (".h5", ".hdf5"):
        return _H5Reader(path, height, width), "h5"
    raise InputError(f"{path}: not a Gen4 events file (expected .dat or .h5)")


def _apply_time_order(reader: Any, path: Path, time_order: str,
                      cache_dir: str | Path | None) -> tuple[Any, int | None]:
    """`time_order` applied to `reader` (module docstring): (reader, number of time regressions, None for as-is)."""
    if time_order == "strict":
        scan_time_regressions(reader.t_slice, reader.num_events, strict_name=str(path))
        return reader, 0
    if time_order == "clamp":
        idx, val = _time_fixes(path, reader, cache_dir)
        return (ClampedTimes(reader, idx, val) if idx.size else reader), int(idx.size)
    return reader, None


def _class_names(keep_classes: tuple[int, ...] | None) -> list[str]:
    """Names of the class ids 0..max(`keep_classes`) (all 7 when None)."""
    if keep_classes is None:
        return list(ALL_CLASS_NAMES)
    return [ALL_CLASS_NAMES[c] if c < len(ALL_CLASS_NAMES) else str(c) for c in range(max(keep_classes) + 1)]


def open_sequence(path: Path, downsample: bool = False, filter_boxes: bool = False,
                  keep_classes: tuple[int, ...] | None = (0, 1, 2), height: int | None = None,
                  width: int | None = None, labels: str | Path | None = None, filters: str | None = None,
                  time_order: str = "clamp", cache_dir: str | Path | None = None) -> IndexedSequence:
    """Open a Gen4 sequence: `path` is the ``<seq>_td.dat``/``<seq>_td.h5`` file (or a folder holding exactly one).

    Args:
        downsample: halve the resolution (events x//2, y//2; boxes /2; height, width halved).
        filters: evaluation filter preset applied to the labels (``"rvt-gen4"``, ``"psee-toolbox"``, ``"none"``;
            `chronofuse.datasets.filters`), sizes scaled to the sequence's resolution. Default: none.
        filter_boxes: shorthand for ``filters="rvt-gen4"``.
        keep_classes: label ids kept (default the official 3); None keeps all 7.
        height, width: sensor size when the file does not state it (default 720, 1280).
        labels: boxes file (default ``<seq>_bbox.npy`` beside the events).
        time_order: ``"clamp"`` (RVT's running-maximum correction, counted), ``"strict"`` (error at the first
            time that goes back) or ``"as-is"`` (module docstring).
        cache_dir: where the clamp's corrected indices are cached (default `chronofuse.datasets.cache`).
    """
    path = Path(path)
    if time_order not in TIME_ORDERS:
        raise InputError(f"time_order must be one of {', '.join(TIME_ORDERS)}, got {time_order!r}")
    if filter_boxes and filters is None:
        filters = DEFAULT_EVAL_FILTER
    scale = 2 if downsample else 1
    box_filter = get_filter(filters, scale)  # validates the name before any file is opened
    path = _events_file(path)
    reader, source = _open_reader(path, height, width)
    try:
        stem = _stem(path)
        boxes = load_boxes_npy(Path(labels) if labels else path.with_name(f"{stem}_bbox.npy"))
        if keep_classes is not None:
            boxes = boxes[np.isin(boxes["class_id"], np.asarray(keep_classes, np.int64))]
        reader, regressions = _apply_time_order(reader, path, time_order, cache_dir)
    except BaseException:
        reader.close()
        raise
    h, w = reader.height, reader.width
    if downsample:
        boxes = boxes.copy()
        for f in ("x", "y", "w", "h"):
            boxes[f] /= 2
        h, w = h // 2, w // 2
    if box_filter is not None:
        boxes = box_filter.apply(boxes)
    last_box = int(boxes["t"][-1]) + 1 if boxes.size else 0
    duration = max(reader.t_last + 1 if reader.num_events else 0, last_box)
    read = (lambda t0, t1: _halve(reader.read(t0, t1))) if downsample else reader.read
    read_index = (lambda i0, i1: _halve(reader.read_index(i0, i1))) if downsample else reader.read_index
    meta = {"dataset": "gen4", "source": source, "events_file": str(path), "window_us": WINDOW_US,
            "stride_us": WINDOW_US, "downsampled": bool(downsample), "downsample_factor": scale,
            "filter_applied": box_filter is not None, "filters": filters or "none",
            "keep_classes": None if keep_classes is None else list(keep_classes),
            "eval_filter": FILTER_PRESETS[DEFAULT_EVAL_FILTER].scaled(scale).as_dict(),
            "sensor_height": reader.height, "sensor_width": reader.width, "num_events": reader.num_events,
            "time_order": time_order, "time_regressions": regressions}
    return IndexedSequence(name=stem, height=h, width=w, duration_us=duration, labels=boxes, reader=read,
                           meta=meta, class_names=_class_names(keep_classes), path=path, closer=reader.close,
                           num_events=reader.num_events, index_reader=read_index)


def find_sequences(root: Path, **_options) -> list[Path]:
    """Every ``*.dat``/``*.h5`` events file below `root` with a ``<seq>_bbox.npy`` beside it (``.dat`` preferred
    when both exist), sorted."""
    root = Path(root)
    if not root.exists():
        raise InputError(f"{root}: not found")
    if root.is_file():
        return [root]
    by_stem: dict[Path, Path] = {}
    for suffix in ("*.h5", "*.dat"):  # .dat last: it wins when both exist
        for p in root.rglob(suffix):
            if p.name.startswith(".tmp") or p.name.endswith("_bbox.npy"):
                continue
            stem = _stem(p)
            if p.with_name(f"{stem}_bbox.npy").is_file():
                by_stem[p.with_name(stem)] = p
    return sorted(by_stem.values())
