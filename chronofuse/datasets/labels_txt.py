"""Parser for FRED-style ``coordinates.txt`` box files (shared by the FRED and EV-Flying loaders).

One box per line::

    time: x1, y1, x2, y2, id, class

* ``time``: seconds from the recording start (float); converted to µs as ``round(time * 1e6)``.
* ``x1, y1`` top-left and ``x2, y2`` bottom-right corner in px (floats accepted).
* ``id``: track id (float or int; optional), ``class``: a name (FRED: drone model) or a number (EV-Flying).
* Several lines may share one time (several objects). Legacy 4-field (``x1, y1, x2, y2``) and 5-field
  (``..., id``) lines are accepted: missing ids become 0, missing classes ``""``.
* Blank lines and lines starting with ``#`` are ignored. Anything else is an `InputError` naming file and line.

Output boxes are `BBOX_DTYPE` (x, y = x1, y1; w = x2 - x1; h = y2 - y1; class_confidence = 1), stably sorted by t.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from chronofuse.errors import InputError
from chronofuse.io import BBOX_DTYPE


@dataclass
class CoordinateRows:
    """Parsed lines of a coordinates file, in file order.

    Attributes:
        t_us: int64 times (µs); x1, y1, x2, y2: float64 corners (px); track_id: int64; cls: class tokens (str);
        line_no: 1-based line numbers (for error messages).
    """

    t_us: np.ndarray
    x1: np.ndarray
    y1: np.ndarray
    x2: np.ndarray
    y2: np.ndarray
    track_id: np.ndarray
    cls: list[str]
    line_no: np.ndarray

    def __len__(self) -> int:
        return int(self.t_us.size)


def _num(tok: str, path: Path, n: int, what: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise InputError(f"{path}:{n}: {what} {tok.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{path}:{n}: {what} is not finite ({tok.strip()})")
    return v


def read_coordinates(path: str | Path) -> CoordinateRows:
    """Parse a ``coordinates.txt`` file (see module docstring). Raises `InputError` on the first bad line."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: labels file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file ({exc.reason})") from None
    t, x1, y1, x2, y2, tid, cls, lines = [], [], [], [], [], [], [], []
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        head, sep, rest = line.partition(":")
        if not sep:
            raise InputError(f"{path}:{n}: expected 'time: x1, y1, x2, y2[, id[, class]]', got {line[:60]!r}")
        ts = _num(head, path, n, "time")
        if ts < 0:
            raise InputError(f"{path}:{n}: negative time {ts}")
        fields = [f.strip() for f in rest.split(",")]
        if fields and fields[-1] == "":  # tolerate a trailing comma
            fields = fields[:-1]
        if not 4 <= len(fields) <= 6:
            raise InputError(f"{path}:{n}: expected 4 to 6 comma-separated fields after the time, got {len(fields)}")
        a, b, c, d = (_num(f, path, n, name) for f, name in zip(fields[:4], ("x1", "y1", "x2", "y2")))
        if c < a or d < b:
            raise InputError(f"{path}:{n}: x2 < x1 or y2 < y1 ({a}, {b}, {c}, {d})")
        track = 0
        if len(fields) >= 5:
            tv = _num(fields[4], path, n, "id")
            if tv < 0 or tv != int(tv):
                raise InputError(f"{path}:{n}: id must be a non-negative integer, got {fields[4]!r}")
            track = int(tv)
        t.append(int(round(ts * 1e6)))
        x1.append(a), y1.append(b), x2.append(c), y2.append(d)
        tid.append(track)
        cls.append(fields[5] if len(fields) == 6 else "")
        lines.append(n)
    f64 = np.float64
    return CoordinateRows(np.asarray(t, np.int64), np.asarray(x1, f64), np.asarray(y1, f64), np.asarray(x2, f64),
                          np.asarray(y2, f64), np.asarray(tid, np.int64), cls, np.asarray(lines, np.int64))


def rows_to_boxes(rows: CoordinateRows, class_id: Callable[[str, int], int]) -> np.ndarray:
    """`BBOX_DTYPE` boxes from parsed rows, stably sorted by t. ``class_id(token, line_no)`` maps class tokens."""
    boxes = np.zeros(len(rows), dtype=BBOX_DTYPE)
    boxes["t"] = rows.t_us
    boxes["x"], boxes["y"] = rows.x1, rows.y1
    boxes["w"], boxes["h"] = rows.x2 - rows.x1, rows.y2 - rows.y1
    boxes["class_id"] = [class_id(c, int(n)) for c, n in zip(rows.cls, rows.line_no)]
    boxes["track_id"] = rows.track_id
    boxes["class_confidence"] = 1.0
    order = np.argsort(boxes["t"], kind="stable")
    return boxes[order]
