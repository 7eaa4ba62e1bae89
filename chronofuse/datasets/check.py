"""Validate a copy of a dataset and summarise it (``chronofuse datasets check PATH --format F``).

Per sequence: it opens (layout, dtypes), every event is scanned in file order in chunks (time non-decreasing,
x < width, y < height, p ∈ {0, 1}), boxes are sorted with finite, non-negative sizes, and no box lies wholly outside
the frame (boxes partly outside are counted, not errors: real annotations are often clipped by the border).
Events and boxes that do not overlap in time are reported as a warning (a clock offset: see FRED's
``time_origin``). Statistics: sequences, duration, events, events/s, boxes per class.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.datasets import find_sequences, load_sequence
from chronofuse.datasets.base import IndexedSequence, Sequence
from chronofuse.errors import InputError
from chronofuse.io import validate_boxes

#: events per scan chunk
SCAN_CHUNK = 1 << 20


@dataclass
class SequenceStats:
    """Statistics of one sequence (times in µs)."""

    name: str
    duration_us: int
    events: int
    boxes: int
    boxes_per_class: dict[str, int]
    boxes_partly_outside: int
    warnings: list[str] = field(default_factory=list)


@dataclass
class CheckReport:
    """Result of `check_dataset`."""

    format: str
    root: str
    sequences: list[SequenceStats] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def duration_us(self) -> int:
        return sum(s.duration_us for s in self.sequences)

    @property
    def events(self) -> int:
        return sum(s.events for s in self.sequences)

    def boxes_per_class(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for s in self.sequences:
            for k, v in s.boxes_per_class.items():
                out[k] = out.get(k, 0) + v
        return out

    def as_dict(self) -> dict[str, Any]:
        dur_s = self.duration_us / 1e6
        return {"format": self.format, "root": self.root, "sequences": len(self.sequences),
                "duration_s": dur_s, "events": self.events,
                "events_per_s": self.events / dur_s if dur_s > 0 else 0.0,
                "boxes": sum(s.boxes for s in self.sequences), "boxes_per_class": self.boxes_per_class(),
                "boxes_partly_outside": sum(s.boxes_partly_outside for s in self.sequences),
                "warnings": [f"{s.name}: {w}" for s in self.sequences for w in s.warnings],
                "problems": list(self.problems)}


def _scan_events(seq: Sequence) -> tuple[int, int | None, int | None]:
    """Scan all events; returns (count, first t, last t). Raises `InputError` on the first bad chunk."""
    if isinstance(seq, IndexedSequence) and seq.index_reader is not None:
        chunks = (seq.read_index(i, i + SCAN_CHUNK) for i in range(0, seq.num_events, SCAN_CHUNK))
    else:
        step = 1_000_000
        chunks = (seq.read_events(t, t + step) for t in range(0, max(seq.duration_us, 1), step))
    n, first, last = 0, None, None
    for ev in chunks:
        if ev.size == 0:
            continue
        t = ev["t"]
        if last is not None and int(t[0]) < last:
            raise InputError(f"{seq.name}: event time goes back at event {n} ({last} -> {int(t[0])} µs)")
        bad = np.flatnonzero(np.diff(t) < 0)
        if bad.size:
            i = int(bad[0])
            raise InputError(f"{seq.name}: event time goes back at event {n + i + 1} "
                             f"({int(t[i])} -> {int(t[i + 1])} µs)")
        if int(t[0]) < 0:
            raise InputError(f"{seq.name}: negative event time {int(t[0])} µs")
        if int(ev["x"].max()) >= seq.width or int(ev["y"].max()) >= seq.height:
            raise InputError(f"{seq.name}: event at x={int(ev['x'].max())} or y={int(ev['y'].max())} outside "
                             f"{seq.width}x{seq.height}")
        if int(ev["p"].max()) > 1:
            raise InputError(f"{seq.name}: polarity {int(ev['p'].max())} not in {{0, 1}}")
        first = int(t[0]) if first is None else first
        last = int(t[-1])
        n += ev.size
    return n, first, last


def check_sequence(seq: Sequence) -> SequenceStats:
    """Validate one open sequence (see module docstring); raises `InputError` on the first hard error."""
    b = seq.labels
    warnings: list[str] = []
    validate_boxes(b, what=f"{seq.name}: labels")  # dtype, sorted by t, finite, non-negative sizes
    if b.size:
        x0, y0, x1, y1 = b["x"], b["y"], b["x"] + b["w"], b["y"] + b["h"]
        outside = (x1 <= 0) | (y1 <= 0) | (x0 >= seq.width) | (y0 >= seq.height)
        if np.any(outside):
            i = int(np.flatnonzero(outside)[0])
            raise InputError(f"{seq.name}: box {i} at t={int(b['t'][i])} µs ({float(x0[i]):g}, {float(y0[i]):g}, "
                             f"{float(b['w'][i]):g}x{float(b['h'][i]):g}) lies outside the "
                             f"{seq.width}x{seq.height} frame")
        partly = int(np.count_nonzero((x0 < 0) | (y0 < 0) | (x1 > seq.width) | (y1 > seq.height)))
    else:
        partly = 0
        warnings.append("no boxes")
    if seq.meta.get("events_available", True):
        n, first, last = _scan_events(seq)
        if n == 0:
            warnings.append("no events")
        elif b.size and (int(b["t"][0]) > last or int(b["t"][-1]) < first):
            warnings.append(f"boxes ({int(b['t'][0])}..{int(b['t'][-1])} µs) and events ({first}..{last} µs) "
                            f"do not overlap in time (clock offset?)")
    else:
        n = 0
    names = seq.class_names
    per_class: dict[str, int] = {}
    for cid, cnt in zip(*np.unique(b["class_id"], return_counts=True)):
        key = names[int(cid)] if int(cid) < len(names) else str(int(cid))
        per_class[key] = int(cnt)
    return SequenceStats(seq.name, int(seq.duration_us), int(n), int(b.size), per_class, partly, warnings)


def check_dataset(root: str | Path, format: str, keep_going: bool = False, max_sequences: int | None = None,
                  **options: Any) -> CheckReport:
    """Validate every sequence of `format` below `root`.

    Raises `InputError` on the first hard error, unless `keep_going`: then problems are collected in the report.
    `options` go to `find_sequences` (e.g. ``split_file``) and `load_sequence`.
    """
    root = Path(root)
    find_opts = {k: options.pop(k) for k in ("split_file", "split") if k in options}
    paths = find_sequences(root, format=format, **find_opts)
    if not paths:
        raise InputError(f"{root}: no {format} sequences found")
    if max_sequences is not None:
        paths = paths[: int(max_sequences)]
    report = CheckReport(format=format, root=str(root))
    for p in paths:
        try:
            with load_sequence(p, format=format, **options) as seq:
                report.sequences.append(check_sequence(seq))
        except InputError as exc:
            if not keep_going:
                raise
            report.problems.append(str(exc))
    return report


def format_report(rep: dict[str, Any]) -> str:
    """Human-readable summary of `CheckReport.as_dict()`."""
    lines = [f"{rep['format']} dataset at {rep['root']}",
             f"  sequences      {rep['sequences']}",
             f"  duration       {rep['duration_s']:.3f} s",
             f"  events         {rep['events']}",
             f"  events/s       {rep['events_per_s']:.1f}",
             f"  boxes          {rep['boxes']} ({rep['boxes_partly_outside']} partly outside the frame)"]
    for k, v in sorted(rep["boxes_per_class"].items()):
        lines.append(f"    {k:<14} {v}")
    for w in rep["warnings"]:
        lines.append(f"  warning: {w}")
    for pr in rep["problems"]:
        lines.append(f"  problem: {pr}")
    return "\n".join(lines)
