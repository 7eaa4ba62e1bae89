"""EV-Flying (birds, insects and drones seen by an event camera; 1280×720 by default).

Layout::

    <root>/<split>/<seq>/<seq>.npy          events
    <root>/<split>/<seq>/coordinates.txt    boxes in FRED's line format, numeric class (1 bird, 2 insect, 3 drone)

Events ``.npy`` (opened with ``np.load(mmap_mode="r")``: a window read bisects the time column, nothing else is
read) may be

* a structured array with fields t, x, y, p in any order (aliases: ``ts``/``timestamp`` for t, ``polarity``/``pol``
  for p), or
* an (N, 4) numeric array with columns ``[t, x, y, p]`` or ``[x, y, t, p]`` (the last column is always p). The
  order is detected from which of column 0 / column 2 is non-decreasing (checked on up to 65 536 sampled rows);
  when both are, the one exceeding the sensor size is t; otherwise pass ``columns="txyp"`` or ``"xytp"``.

Time is in µs unless ``time_unit`` says ``"s"``, ``"ms"`` or ``"ns"`` (converted with rounding to int µs).
Polarity -1/1 or 0/1 (any value > 0 is ON) maps to 0/1. Classes: EV-Flying's 1 bird, 2 insect, 3 drone become our
ids 1 bird, 2 insect, 0 drone — the synthetic class map (CONTRACTS.md "Labels"). Suggested windows: 33.33 ms.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chronofuse.datasets.base import IndexedSequence
from chronofuse.datasets.gen4 import bisect_left
from chronofuse.datasets.labels_txt import read_coordinates, rows_to_boxes
from chronofuse.errors import InputError
from chronofuse.io import EVENT_DTYPE, WindowReads, empty_events

CLASS_NAMES = ["drone", "bird", "insect"]
#: EV-Flying numeric class -> our class id
CLASS_FROM_EVFLYING = {1: 1, 2: 2, 3: 0}
HEIGHT, WIDTH = 720, 1280
WINDOW_US = 33_333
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
        except Exception as exc:  # noqa: BLE001 - numpy raises several types for corrupt files
            raise InputError(f"{self.path}: cannot read events .npy ({type(exc).__name__}: {exc})") from None
        self._arr = arr
        self.height, self.width = int(height), int(width)
        self.factor = _UNIT[time_unit]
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
        else:
            if arr.ndim != 2 or arr.shape[1] != 4:
                raise InputError(f"{self.path}: expected a structured array or N×4 columns, got shape {arr.shape}")
            if arr.dtype.kind not in "iuf":
                raise InputError(f"{self.path}: non-numeric events dtype {arr.dtype}")
            if columns is None:
                columns = self._detect(arr)
            if columns not in ("txyp", "xytp"):
                raise InputError(f"columns must be 'txyp' or 'xytp', got {columns!r}")
            cols = {k: arr[:, i] for i, k in enumerate(columns)}
            self.layout = columns
        for k in "txyp":
            if cols[k].dtype.kind not in "iuf":
                raise InputError(f"{self.path}: events field {k!r} is not numeric ({cols[k].dtype})")
        self._t, self._x, self._y, self._p = cols["t"], cols["x"], cols["y"], cols["p"]
        self.num_events = int(self._t.shape[0])
        self._int_us = self._t.dtype.kind in "iu" and self.factor == 1.0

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
    def t_last(self) -> int:
        return int(self._to_us(np.asarray(self._t[-1:]))[0]) if self.num_events else 0

    def close(self) -> None:
        mm = getattr(self._arr, "_mmap", None)
        self._arr = self._t = self._x = self._y = self._p = None  # type: ignore[assignment]
        if mm is not None:
            mm.close()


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
    return IndexedSequence(name=path.name, height=reader.height, width=reader.width, duration_us=duration,
                           labels=boxes, reader=reader.read, meta=meta, class_names=list(CLASS_NAMES), path=path,
                           closer=reader.close, num_events=reader.num_events, index_reader=reader.read_index)


def find_sequences(root: Path, split: str | None = None, labels_file: str = LABELS_FILE, **_options) -> list[Path]:
    """EV-Flying sequence folders (``coordinates.txt`` + an events ``.npy``) below `root` (or ``root/split``)."""
    root = Path(root)
    if split is not None:
        root = root / split
    if not root.exists():
        raise InputError(f"{root}: not found")
    if root.is_file():
        return [root.parent]
    cands = [root] if (root / labels_file).is_file() else sorted(p.parent for p in root.rglob(labels_file))
    return [p for p in cands if _events_file(p) is not None and not p.name.startswith(".tmp")]
