"""FRED, the Florence RGB-Event Drone dataset (Magrini et al., ACM MM 2025): Prophesee EVK4, 1280×720, drones.

A sequence is a folder::

    <seq>/coordinates.txt        boxes, one per line: ``time: x1, y1, x2, y2, id, class``
                                 (time in s from the recording start; class = drone model name)
    <seq>/Event/events.raw       events, Prophesee EVT 3.0
    <seq>/Event/events.h5        (optional) events as /events/{t,x,y,p}; used instead of the .raw when present

Boxes are parsed by `chronofuse.datasets.labels_txt` (legacy 4-/5-field lines and float coordinates accepted).
Every drone model maps to class 0 ``drone`` by default; the model names are kept in ``seq.meta["models"]`` and
``class_map={"<model>": id, ...}`` (with ``class_names=[...]``) gives a per-model mapping.

EVT3 decoding uses the ``evt3`` PyPI package (Rust, bounded-memory batches). ``expelliarmus`` 1.1.12 is not used
for EVT3: its decoder adds a spurious 4096 µs whenever the 12-bit time-low field decreases after a TIME_HIGH word
(upstream issue #19, "Different duration compared to metavision_studio"), which is every 4.096 ms in camera data.
EVT3 cannot be read from the middle (the decoder state — time base, row — depends on everything before), so the
first open decodes the file once, in 8 MiB batches (peak memory ~ one batch plus its events), into a cache
``events.h5`` (`chronofuse.io` layout, Blosc) and later window reads go through `EventsReader` (O(log n)).
The cache lives in ``cache_dir`` (default ``$CHRONOFUSE_CACHE_DIR`` or ``~/.cache/chronofuse``), named by a hash of
the raw file's absolute path, size and mtime, so a changed file is decoded again.

Splits: FRED ships split lists (canonical and challenging). `find_sequences` accepts ``split_file=`` (a text file
with one sequence name — or path relative to the root — per line; blank lines and ``#`` comments ignored; names
may also be separated by commas or spaces) or ``split=NAME`` which resolves ``<root>/splits/NAME.txt``,
``<root>/NAME.txt`` or a folder ``<root>/NAME/`` (the train/val/test folder layout). Suggested windows: 33.33 ms.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.datasets.base import IndexedSequence
from chronofuse.datasets.labels_txt import read_coordinates, rows_to_boxes
from chronofuse.errors import InputError
from chronofuse.io import EventsReader, EventsWriter, make_events

CLASS_NAMES = ["drone"]
HEIGHT, WIDTH = 720, 1280
WINDOW_US = 33_333
LABELS_FILE = "coordinates.txt"
RAW_BATCH_BYTES = 8 << 20


# -- EVT3 -------------------------------------------------------------------------------------------------------
def raw_header(path: Path) -> dict[str, str]:
    """The ``% key value`` header lines of a Prophesee ``.raw`` file (``% end`` closes it)."""
    header: dict[str, str] = {}
    with open(path, "rb") as f:
        while True:
            pos = f.tell()
            if f.read(1) != b"%":
                f.seek(pos)
                break
            line = f.readline().decode("latin-1").strip()
            key, _, value = line.partition(" ")
            if key == "end":
                break
            if key:
                header[key] = value.strip()
    return header


def _check_evt3(path: Path, header: dict[str, str]) -> None:
    evt = header.get("evt")
    fmt = header.get("format", "")
    if (evt is not None and not evt.startswith("3")) or (fmt and not fmt.upper().startswith("EVT3")):
        raise InputError(f"{path}: not an EVT 3.0 file (header says evt={evt!r}, format={fmt!r})")


def default_cache_dir() -> Path:
    """``$CHRONOFUSE_CACHE_DIR`` or ``~/.cache/chronofuse``."""
    env = os.environ.get("CHRONOFUSE_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "chronofuse"


def cache_path(raw: Path, cache_dir: str | Path | None = None) -> Path:
    """Cache file for a decoded ``.raw`` (depends on absolute path, size, mtime and the decoder version)."""
    import evt3  # noqa: PLC0415 - optional heavy import

    st = raw.stat()
    key = f"{raw.resolve()}|{st.st_size}|{st.st_mtime_ns}|evt3-{evt3.__version__}".encode()
    name = f"{raw.parent.parent.name}-{raw.stem}-{hashlib.sha1(key).hexdigest()[:16]}.events.h5"
    return (Path(cache_dir) if cache_dir is not None else default_cache_dir()) / name


def decode_evt3_to_h5(raw: Path, out: Path, height: int | None = None, width: int | None = None,
                      batch_bytes: int = RAW_BATCH_BYTES) -> Path:
    """Decode an EVT3 ``.raw`` into an ``events.h5`` (`chronofuse.io` layout), batch by batch, atomically."""
    import evt3  # noqa: PLC0415

    if not raw.is_file():
        raise InputError(f"{raw}: events file not found")
    _check_evt3(raw, raw_header(raw))
    try:
        dec = evt3.decode_file_batches(str(raw), batch_bytes=int(batch_bytes))
        w, h = dec.sensor_size
    except OSError as exc:
        raise InputError(f"{raw}: cannot decode EVT3 ({exc})") from None
    h, w = int(height or h or HEIGHT), int(width or w or WIDTH)
    out.parent.mkdir(parents=True, exist_ok=True)
    with EventsWriter(out, h, w) as wr:
        try:
            for batch in dec:
                if len(batch):
                    t = np.asarray(batch.t)
                    if t.size and int(t.max()) > np.iinfo(np.int64).max:
                        raise InputError(f"{raw}: timestamp overflow")
                    wr.append(make_events(t.astype(np.int64), batch.x, batch.y, batch.p))
        except OSError as exc:
            raise InputError(f"{raw}: cannot decode EVT3 (truncated or corrupt?): {exc}") from None
        except InputError as exc:
            raise InputError(f"{raw}: decoded events are invalid (corrupt file?): {exc}") from None
    return out


def _cached_reader(raw: Path, cache_dir: str | Path | None, height: int | None, width: int | None) -> EventsReader:
    target = cache_path(raw, cache_dir)
    if not target.is_file():
        decode_evt3_to_h5(raw, target, height, width)
    return EventsReader(target)


# -- sequences --------------------------------------------------------------------------------------------------
def _has_events_group(path: Path) -> bool:
    import h5py  # noqa: PLC0415

    try:
        with h5py.File(path, "r") as f:
            return "events" in f and "t" in f["events"]
    except OSError:
        return False


def find_events(seq_dir: Path) -> Path | None:
    """The events file of a FRED sequence folder: an HDF5 with /events first, else an EVT3 ``.raw``."""
    for folder in (seq_dir / "Event", seq_dir):
        if not folder.is_dir():
            continue
        for p in sorted(folder.glob("*.h5")) + sorted(folder.glob("*.hdf5")):
            if not p.name.startswith(".tmp") and _has_events_group(p):
                return p
    for folder in (seq_dir / "Event", seq_dir):
        if (folder / "events.raw").is_file():
            return folder / "events.raw"
        raws = sorted(folder.glob("*.raw")) if folder.is_dir() else []
        if raws:
            return raws[0]
    return None


def _class_mapper(class_map: dict[str, int] | None, path: Path):
    if class_map is None:
        return lambda token, line: 0
    lut = {str(k).strip().lower(): int(v) for k, v in class_map.items()}

    def f(token: str, line: int) -> int:
        v = lut.get(token.strip().lower())
        if v is None:
            raise InputError(f"{path}:{line}: drone model {token!r} not in class_map ({', '.join(sorted(lut))})")
        return v

    return f


def open_sequence(path: Path, class_map: dict[str, int] | None = None, class_names: list[str] | None = None,
                  events: str | Path | None = None, cache_dir: str | Path | None = None,
                  labels_file: str = LABELS_FILE, time_origin: str = "raw", height: int | None = None,
                  width: int | None = None) -> IndexedSequence:
    """Open a FRED sequence folder.

    Args:
        class_map: drone model name -> class id (case-insensitive); default: every model -> 0 (``drone``).
        class_names: names for the ids of `class_map` (default ``["drone"]``, or the map's keys by id).
        events: events file to use (default: `find_events`).
        cache_dir: where decoded ``.raw`` files are cached (default `default_cache_dir`).
        labels_file: boxes file name inside the folder (``coordinates.txt``).
        time_origin: ``"raw"`` keeps the camera timestamps; ``"first_event"`` subtracts the first event time
            (use it if a recording's clock does not start near 0 — ``chronofuse datasets check`` warns).
        height, width: sensor size if the file does not state it (default 720, 1280).
    """
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: not a FRED sequence folder")
    if time_origin not in ("raw", "first_event"):
        raise InputError(f"time_origin must be 'raw' or 'first_event', got {time_origin!r}")
    labels_path = path / labels_file
    rows = read_coordinates(labels_path)
    boxes = rows_to_boxes(rows, _class_mapper(class_map, labels_path))
    ev_path = Path(events) if events is not None else find_events(path)
    if ev_path is None:
        raise InputError(f"{path}: no events (expected Event/events.raw or an HDF5 with /events)")
    if ev_path.suffix == ".raw":
        reader = _cached_reader(ev_path, cache_dir, height, width)
        source = "evt3"
    else:
        reader = EventsReader(ev_path, height=height or HEIGHT, width=width or WIDTH)
        source = "h5"
    offset = reader.t_first if (time_origin == "first_event" and reader.num_events) else 0

    def read(t0: int, t1: int) -> np.ndarray:
        ev = reader.read(t0 + offset, t1 + offset)
        if offset:
            ev["t"] -= offset
        return ev

    def read_index(i0: int, i1: int) -> np.ndarray:
        ev = reader.read_index(i0, i1)
        if offset:
            ev["t"] -= offset
        return ev

    models, counts = np.unique(np.asarray(rows.cls, dtype=object).astype(str), return_counts=True) \
        if len(rows) else (np.zeros(0, str), np.zeros(0, int))
    if class_names is None:
        if class_map is None:
            class_names = list(CLASS_NAMES)
        else:
            n = max(class_map.values()) + 1 if class_map else 1
            class_names = [", ".join(sorted(k for k, v in class_map.items() if v == i)) or str(i) for i in range(n)]
    last_ev = reader.t_last - offset + 1 if reader.num_events else 0
    duration = max(last_ev, int(boxes["t"][-1]) + 1 if boxes.size else 0)
    meta: dict[str, Any] = {"dataset": "fred", "source": source, "events_file": str(ev_path),
                            "window_us": WINDOW_US, "stride_us": WINDOW_US, "time_offset_us": int(offset),
                            "models": {str(m): int(c) for m, c in zip(models, counts)},
                            "class_map": dict(class_map) if class_map else None, "num_events": reader.num_events,
                            "first_event_us": int(reader.t_first) - offset if reader.num_events else None}
    if source == "evt3":
        meta["cache_file"] = str(reader.path)
    return IndexedSequence(name=path.name, height=reader.height, width=reader.width, duration_us=duration,
                           labels=boxes, reader=read, meta=meta, class_names=list(class_names), path=path,
                           closer=reader.close, num_events=reader.num_events, index_reader=read_index)


# -- splits -----------------------------------------------------------------------------------------------------
def read_split_file(path: str | Path) -> list[str]:
    """Sequence names (or root-relative paths) listed in a split file (see module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: split file not found")
    names: list[str] = []
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        names.extend(tok for tok in line.replace(",", " ").split() if tok)
    if not names:
        raise InputError(f"{path}: split file lists no sequences")
    return names


def _all_sequences(root: Path, labels_file: str) -> list[Path]:
    if (root / labels_file).is_file():
        return [root]
    return sorted(p.parent for p in root.rglob(labels_file) if not p.parent.name.startswith(".tmp"))


def find_sequences(root: Path, split_file: str | Path | None = None, split: str | None = None,
                   labels_file: str = LABELS_FILE, **_options) -> list[Path]:
    """FRED sequence folders (holding ``coordinates.txt``) below `root`, optionally restricted to a split."""
    root = Path(root)
    if not root.exists():
        raise InputError(f"{root}: not found")
    if split is not None and split_file is None:
        for cand in (root / "splits" / f"{split}.txt", root / f"{split}.txt"):
            if cand.is_file():
                split_file = cand
                break
        else:
            if (root / split).is_dir():
                return _all_sequences(root / split, labels_file)
            raise InputError(f"{root}: split {split!r} not found (no splits/{split}.txt, {split}.txt or {split}/)")
    seqs = _all_sequences(root, labels_file)
    if split_file is None:
        return seqs
    sf = Path(split_file)
    if not sf.is_absolute() and not sf.exists():
        sf = root / sf
    wanted = read_split_file(sf)
    by_rel = {p.relative_to(root).as_posix(): p for p in seqs}
    by_name: dict[str, list[Path]] = {}
    for p in seqs:
        by_name.setdefault(p.name, []).append(p)
    out = []
    for w in wanted:
        w = w.strip("/")
        if w in by_rel:
            out.append(by_rel[w])
        elif len(by_name.get(w, [])) == 1:
            out.append(by_name[w][0])
        elif w in by_name:
            raise InputError(f"{sf}: sequence name {w!r} is ambiguous under {root} ({len(by_name[w])} folders)")
        else:
            raise InputError(f"{sf}: sequence {w!r} not found under {root}")
    return out
