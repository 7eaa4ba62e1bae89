"""EV-Flying (Magrini et al., CVPR Workshops 2025): birds, insects and drones seen by an event camera, 1280×720.

Layout as released (MagriniGabriele/Ev-Flying README; one zip per sequence on the dataset page, unpacked in
place)::

    <root>/{Train,Test}/<id>/<id>.npy          events
    <root>/{Train,Test}/<id>/coordinates.txt   boxes, ``time: x1, y1, x2, y2, id, class`` (class 1 bird, 2 insect,
                                               3 drone; time in s from the recording start)
    <root>/{Train,Test}/<id>/tracks.txt        per-object tracks (not read here)

Split folders are matched case-insensitively (``split="test"`` finds ``Test/``). The drone sequences come as a
separate extract from FRED, unpacked into the same folders.

Events ``.npy`` (opened with ``np.load(mmap_mode="r")``: a window read bisects the time column, nothing else is
read) may be

* the released form: float64 (N, 6) columns ``x, y, p, t_us, id, class`` — every event labelled with the object
  it belongs to (``id`` -1 and class 0 = background). `EvFlyingSequence.read_event_objects` /
  ``read_index_objects`` return those per-event ids and classes aligned with ``read_events`` / ``read_index``;
* a structured array with fields t, x, y, p in any order (aliases: ``ts``/``timestamp`` for t, ``polarity``/``pol``
  for p), or
* an (N, 4) numeric array with columns ``[t, x, y, p]`` or ``[x, y, t, p]`` (the last column is always p). The
  order is detected from which of column 0 / column 2 is non-decreasing (checked on up to 65 536 sampled rows);
  when both are, the one exceeding the sensor size is t; otherwise pass ``columns="txyp"`` or ``"xytp"``.

Any other shape is an `InputError` naming it.

Time is in µs unless ``time_unit`` says ``"s"``, ``"ms"`` or ``"ns"`` (converted with rounding to int µs).
Polarity -1/1 or 0/1 (any value > 0 is ON) maps to 0/1. Classes: EV-Flying's 1 bird, 2 insect, 3 drone become our
ids 1 bird, 2 insect, 0 drone — the synthetic class map (CONTRACTS.md "Labels"). Suggested windows: the default
period (`chronofuse.units.DEFAULT_PERIOD_US`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from chronofuse.classes import SYNTHETIC_CLASS_IDS, SYNTHETIC_CLASSES
from chronofuse.datasets.base import IndexedSequence
from chronofuse.datasets.gen4 import bisect_left
from chronofuse.datasets.labels_txt import read_coordinates, rows_to_boxes
from chronofuse.errors import InputError
from chronofuse.io import EVENT_DTYPE, WindowReads, empty_events
from chronofuse.units import DEFAULT_PERIOD_US

CLASS_NAMES = list(SYNTHETIC_CLASSES)
#: EV-Flying numeric class -> our class id
CLASS_FROM_EVFLYING = {k: SYNTHETIC_CLASS_IDS[name] for k, name in ((1, "bird"), (2, "insect"), (3, "drone"))}
#: per-event labels of the released N×6 arrays: object id (-1 background) and our class id (-1 background)
OBJECT_DTYPE = np.dtype([("track_id", "<i8"), ("class_id", "<i2")])
#: released N×6 column order
COLUMNS_6 = ("x", "y", "p", "t", "id", "class")
HEIGHT, WIDTH = 720, 1280
WINDOW_US = DEFAULT_PERIOD_US
LABELS_FILE = "coordinates.txt"
_UNIT = {"us": 1.0, "ms": 1e3, "s": 1e6, "ns": 1e-3}
_ALIASES = {"t": ("t", "ts", "timestamp", "time"), "x": ("x",), "y": ("y",), "p": ("p", "polarity", "pol")}


def _nondecreasing(col: np.ndarray) -> bool:
    n = col.shape[0]
    if n < 2:
        return True
    idx = np.unique(np.concatenate([np.arange(min(n, 4096)), np.linspace(0, n - 1, min(n, 65536)).astype(np.int64)]))
    s = np.asarray(col[idx], dtype=np.float64)
    return bool(np.all(np.diff(s) >= 0))


class NpyEvents(WindowReads):
    """Lazy reader of an EV-Flying events ``.npy`` (see module docstring)."""

    def __init__(self, path: Path, columns: str | None = None, time_unit: str = "us", height: int = HEIGHT,
                 width: int = WIDTH) -> None:
        self.path = Path(path)
        if time_unit not in _UNIT:
            raise InputError(f"time_unit must be one of {', '.join(_UNIT)}, got {time_unit!r}")
        if not self.path.is_file():
            raise InputError(f"{self.path}: events file not found")
        try:
            arr = np.load(self.path, mmap_mode="r", allow_pickle=False)
        except Exception as exc:
            raise InputError(f"{self.path}: cannot read events .npy ({type(exc).__name__}: {exc})") from None
        self._arr = arr
        self._id = self._cls = None
        self.height, self.width = int(height), int(width)
        self.factor = _UNIT[time_unit]
        cols = self._columns(arr, columns)
        for k in "txyp":
            if cols[k].dtype.kind not in "iuf":
                raise InputError(f"{self.path}: events field {k!r} is not numeric ({cols[k].dtype})")
        self._t, self._x, self._y, self._p = cols["t"], cols["x"], cols["y"], cols["p"]
        self.num_events = int(self._t.shape[0])
        self._int_us = self._t.dtype.kind in "iu" and self.factor == 1.0

    def _columns(self, arr: np.ndarray, columns: str | None) -> dict[str, np.ndarray]:
        """The t, x, y, p columns of a structured, N×6 (released) or N×4 array; sets `layout` (and the per-event
        object ids and classes of the N×6 layout)."""
        if arr.dtype.names:
            if arr.ndim != 1:
                raise InputError(f"{self.path}: structured events must be 1-D, got shape {arr.shape}")
            cols = {}
            for k, names in _ALIASES.items():
                hit = next((n for n in names if n in arr.dtype.names), None)
                if hit is None:
                    raise InputError(f"{self.path}: events lack field {k!r} (fields: {list(arr.dtype.names)})")
                cols[k] = arr[hit]
            self.layout = "structured"
            return cols
        if arr.ndim == 2 and arr.shape[1] == 6:
            if arr.dtype.kind not in "iuf":
                raise InputError(f"{self.path}: non-numeric events dtype {arr.dtype}")
            cols = {k: arr[:, i] for i, k in enumerate(COLUMNS_6)}
            self._id, self._cls = cols.pop("id"), cols.pop("class")
            self.layout = "xypt-id-class"
            return cols
        if arr.ndim != 2 or arr.shape[1] != 4:
            raise InputError(f"{self.path}: expected the released float64 N×6 array (x, y, p, t_us, id, class), "
                             f"N×4 columns or a structured array, got shape {arr.shape}")
        if arr.dtype.kind not in "iuf":
            raise InputError(f"{self.path}: non-numeric events dtype {arr.dtype}")
        if columns is None:
            columns = self._detect(arr)
        if columns not in ("txyp", "xytp"):
            raise InputError(f"columns must be 'txyp' or 'xytp', got {columns!r}")
        cols = {k: arr[:, i] for i, k in enumerate(columns)}
        self.layout = columns
        return cols

    def _detect(self, arr: np.ndarray) -> str:
        m0, m2 = _nondecreasing(arr[:, 0]), _nondecreasing(arr[:, 2])
        if m0 != m2:
            return "txyp" if m0 else "xytp"
        if m0 and arr.shape[0]:
            big0 = float(np.max(arr[:, 0][:: max(1, arr.shape[0] // 65536)])) >= self.width
            big2 = float(np.max(arr[:, 2][:: max(1, arr.shape[0] // 65536)])) >= self.height
            if big0 != big2:
                return "txyp" if big0 else "xytp"
        raise InputError(f"{self.path}: cannot tell the time column of the N×4 events (pass columns='txyp' or 'xytp')")

    def _to_us(self, t: np.ndarray) -> np.ndarray:
        if self._int_us:
            return t.astype(np.int64)
        return np.rint(t.astype(np.float64) * self.factor).astype(np.int64)

    def index_of(self, t_us: int) -> int:
        """First event index with time (µs) >= `t_us`."""
        if self._int_us:
            return bisect_left(self._t, int(t_us))
        i = bisect_left(self._t, (t_us - 1) / self.factor)
        k = 1024
        while i < self.num_events:  # refine over the (<= 1.5 µs wide) rounding band
            chunk = self._to_us(np.asarray(self._t[i:i + k]))
            j = int(np.searchsorted(chunk, t_us, side="left"))
            if j < chunk.size:
                return i + j
            i, k = i + chunk.size, k * 2
        return self.num_events

    def read_index(self, i0: int, i1: int) -> np.ndarray:
        i0, i1 = max(0, int(i0)), min(self.num_events, int(i1))
        if i1 <= i0:
            return empty_events()
        ev = np.empty(i1 - i0, dtype=EVENT_DTYPE)
        ev["t"] = self._to_us(np.asarray(self._t[i0:i1]))
        ev["x"] = np.asarray(self._x[i0:i1])
        ev["y"] = np.asarray(self._y[i0:i1])
        ev["p"] = np.asarray(self._p[i0:i1]) > 0
        return ev

    @property
    def has_objects(self) -> bool:
        """Whether the file labels every event with an object (the released N×6 form)."""
        return self._id is not None

    def read_index_objects(self, i0: int, i1: int) -> np.ndarray:
        """`OBJECT_DTYPE` labels of events ``[i0, i1)``: object id (-1 background), our class id (-1 background)."""
        i0, i1 = max(0, int(i0)), min(self.num_events, int(i1))
        out = np.full(max(i1 - i0, 0), -1, dtype=OBJECT_DTYPE)
        if out.size and self._id is not None:
            ids = np.asarray(self._id[i0:i1])
            cls = np.rint(np.asarray(self._cls[i0:i1])).astype(np.int64)
            lut = np.full(4, -1, np.int64)
            for k, v in CLASS_FROM_EVFLYING.items():
                lut[k] = v
            bad = (cls < 0) | (cls > 3)
            if bad.any():
                raise InputError(f"{self.path}: event {i0 + int(np.flatnonzero(bad)[0])} has class "
                                 f"{cls[bad][0]} (expected 0 background, 1 bird, 2 insect, 3 drone)")
            out["track_id"] = np.where(ids < 0, -1, np.rint(ids)).astype(np.int64)
            out["class_id"] = np.where(out["track_id"] < 0, -1, lut[cls])
        return out

    @property
    def t_last(self) -> int:
        return int(self._to_us(np.asarray(self._t[-1:]))[0]) if self.num_events else 0

    def close(self) -> None:
        mm = getattr(self._arr, "_mmap", None)
        self._arr = self._t = self._x = self._y = self._p = self._id = self._cls = None  # type: ignore[assignment]
        if mm is not None:
            mm.close()


@dataclass
class EvFlyingSequence(IndexedSequence):
    """An `IndexedSequence` that also returns the per-event object labels of the released arrays.

    ``read_event_objects(t0_us, t1_us)`` is aligned with ``read_events(t0_us, t1_us)`` (same events, same order),
    ``read_index_objects(i0, i1)`` with ``read_index``; both give `OBJECT_DTYPE` (all -1 when the file has no
    per-event labels: ``meta["per_event_labels"]`` says which).
    """

    objects_by_index: Callable[[int, int], np.ndarray] | None = None
    index_of: Callable[[int], int] | None = None

    def read_index_objects(self, i0: int, i1: int) -> np.ndarray:
        """Per-event object labels of events ``[i0, i1)`` in file order."""
        return self.objects_by_index(int(i0), int(i1))  # type: ignore[misc]

    def read_event_objects(self, t0_us: int, t1_us: int) -> np.ndarray:
        """Per-event object labels of the events with ``t0_us <= t < t1_us`` (µs)."""
        if t1_us <= t0_us:
            return np.zeros(0, OBJECT_DTYPE)
        return self.read_index_objects(self.index_of(int(t0_us)), self.index_of(int(t1_us)))  # type: ignore[misc]


def _class_id(labels_path: Path):
    def f(token: str, line: int) -> int:
        try:
            v = float(token)
        except ValueError:
            v = -1.0
        if v not in CLASS_FROM_EVFLYING:
            raise InputError(f"{labels_path}:{line}: class {token!r} is not 1 (bird), 2 (insect) or 3 (drone)")
        return CLASS_FROM_EVFLYING[int(v)]

    return f


def _events_file(folder: Path) -> Path | None:
    own = folder / f"{folder.name}.npy"
    if own.is_file():
        return own
    npys = sorted(p for p in folder.glob("*.npy") if not p.name.startswith(".tmp"))
    return npys[0] if len(npys) == 1 else None


def open_sequence(path: Path, columns: str | None = None, time_unit: str = "us", height: int = HEIGHT,
                  width: int = WIDTH, labels_file: str = LABELS_FILE) -> IndexedSequence:
    """Open an EV-Flying sequence folder (or its ``<seq>.npy``)."""
    path = Path(path)
    if path.is_file() and path.suffix == ".npy":
        path = path.parent
    if not path.is_dir():
        raise InputError(f"{path}: not an EV-Flying sequence folder")
    npy = _events_file(path)
    if npy is None:
        raise InputError(f"{path}: no events file {path.name}.npy")
    labels_path = path / labels_file
    boxes = rows_to_boxes(read_coordinates(labels_path), _class_id(labels_path))
    reader = NpyEvents(npy, columns=columns, time_unit=time_unit, height=height, width=width)
    duration = max(reader.t_last + 1 if reader.num_events else 0, int(boxes["t"][-1]) + 1 if boxes.size else 0)
    meta = {"dataset": "evflying", "events_file": str(npy), "layout": reader.layout, "time_unit": time_unit,
            "window_us": WINDOW_US, "stride_us": WINDOW_US, "num_events": reader.num_events,
            "class_from_evflying": {str(k): v for k, v in CLASS_FROM_EVFLYING.items()}}
    meta["per_event_labels"] = reader.has_objects
    return EvFlyingSequence(name=path.name, height=reader.height, width=reader.width, duration_us=duration,
                            labels=boxes, reader=reader.read, meta=meta, class_names=list(CLASS_NAMES), path=path,
                            closer=reader.close, num_events=reader.num_events, index_reader=reader.read_index,
                            objects_by_index=reader.read_index_objects, index_of=reader.index_of)


def _split_folder(root: Path, split: str) -> Path:
    if (root / split).is_dir():
        return root / split
    hits = [p for p in sorted(root.iterdir()) if p.is_dir() and p.name.lower() == split.lower()] \
        if root.is_dir() else []
    if len(hits) == 1:
        return hits[0]
    names = ", ".join(p.name for p in sorted(root.iterdir()) if p.is_dir()) if root.is_dir() else ""
    raise InputError(f"{root}: split {split!r} not found (folders: {names or 'none'})")


def find_sequences(root: Path, split: str | None = None, labels_file: str = LABELS_FILE, **_options) -> list[Path]:
    """EV-Flying sequence folders (``coordinates.txt`` + an events ``.npy``) below `root` (or its `split` folder,
    matched case-insensitively: ``test`` finds ``Test/``).

    Raises `InputError` for a folder whose ``<id>.npy`` has no ``coordinates.txt``, and for zips not unpacked.
    """
    root = Path(root)
    if not root.exists():
        raise InputError(f"{root}: not found")
    if split is not None:
        root = _split_folder(root, split)
    if root.is_file():
        return [root.parent]
    cands = [root] if (root / labels_file).is_file() else sorted(p.parent for p in root.rglob(labels_file))
    seqs = [p for p in cands if _events_file(p) is not None and not p.name.startswith(".tmp")]
    have = set(cands)
    orphans = sorted(p.parent for p in root.rglob("*.npy")
                     if p.stem == p.parent.name and p.parent not in have and not p.parent.name.startswith(".tmp"))
    if orphans:
        raise InputError(f"{orphans[0]}: has {orphans[0].name}.npy but no {labels_file} "
                         f"({len(orphans)} such folder(s))")
    if not seqs:
        zips = sorted(root.rglob("*.zip"))
        if zips:
            z = zips[0]
            raise InputError(f"{root}: {len(zips)} .zip archive(s) (e.g. {z.relative_to(root)}) but no unpacked "
                             f"sequence: unzip each in place first (unzip -q {z.name} -d "
                             f"{(z.parent / z.stem).relative_to(root)})")
    return seqs
