"""FRED, the Florence RGB-Event Drone dataset (Magrini et al., ACM MM 2025): Prophesee EVK4, 1280×720, drones.

A sequence is a folder named by its id, holding ``coordinates.txt`` and an ``Event/`` folder. Two forms are
published (miccunifi/FRED README and the dataset pages):

* the release: one zip per sequence (``train/<id>.zip``, ``test/<id>.zip``), unpacked to
  ``{train,test}/<id>/`` (some archives add one more ``<id>/`` level): event frames, RGB frames and
  ``Event/events.hdf5`` — a **Prophesee HDF5 event file** (``/CD/events`` x u2, y u2, p i2, t i8, compressed
  with Prophesee's ECF codec, HDF5 filter 36559 = 0x8ECF; openeb ``hdf5_event_file_writer.cpp``);
* the Drive mirror: ``<id>/Event/events.raw`` (**EVT 3.0**) and ``Event/events.raw.tmp_index`` (Metavision's
  index, which records ``% ts_shift_us``).

``coordinates.txt``: one box per line, ``time: x1, y1, x2, y2[, id[, class]]`` (time in s on the frame clock; class =
drone model name). Boxes are parsed by `chronofuse.datasets.labels_txt`. Every drone model maps to class 0
``drone`` by default; the model names are kept in ``seq.meta["models"]``, and ``class_map={"<model>": id, ...}``
(with ``class_names=[...]``) gives a per-model mapping.

**Clock.** The Metavision SDK shifts timestamps by default ("Timestamp Shifting" in its docs): a RAW file's times
start at ``ts_shift`` = the first EVT3 TIME_HIGH's period minus one, × 4096 µs (openeb ``evt3_decoder.h``:
``t = time_high; if (t > 0) --t; timestamp_shift_ = t << 12``), and the SDK saves that value in the index file as
``% ts_shift_us`` (openeb ``i_events_stream.cpp``; valid while its ``% size`` equals the RAW's size). FRED's frames
and boxes are on that shifted clock. ``time_origin="metavision"`` (the default) subtracts it: from the index file
when present and valid, else from the first TIME_HIGH — exactly the SDK's rule; for an HDF5 event file it subtracts
the root attribute ``time_shift`` when present (openeb ``hdf5_event_file_reader.cpp``; files converted from RAW by
the SDK are already shifted and have none). ``time_origin="raw"`` keeps the stored times (the ``evt3`` package does
not shift), ``"first_event"`` subtracts the first event's time. ``chronofuse datasets check`` warns when boxes
lie in event-free time (a clock that is off).

**Decoders** (``pip install 'chronofuse-simbench[fred]'``; missing ones give a one-line error naming the extra):
EVT3 through the ``evt3`` package (Rust; spec-exact on camera files — ``expelliarmus`` 1.1.12 mis-times EVT3,
its issues #19/#20); ECF through the ``evlib`` package's Rust ECF block decoder, fed each raw chunk read with
h5py's ``read_direct_chunk`` (evlib's own whole-file HDF5 reader guesses a 4-byte prefix in every chunk and
mis-decodes files written by Prophesee's codec; its block decoder matches the codec). When an ECF HDF5 plugin is
installed (``HDF5_PLUGIN_PATH`` pointing at Prophesee's ``hdf5_ecf`` build), h5py reads the file directly.
Neither format can be read from the middle cheaply, so the first open decodes the file once, in bounded batches,
into a cache ``events.h5`` (`chronofuse.io` layout, Blosc) in ``cache_dir`` (default ``$CHRONOFUSE_CACHE_DIR`` or
``~/.cache/chronofuse``), named by a hash of the source's path, size and mtime; later window reads are O(log n).

**Splits** (miccunifi/FRED ``dataset_splits/``): ``canonical/{train,test}_split.txt`` and
``challenging/challenging_{train,test}_split.txt``, one sequence id per line (``9`` or ``9/``). ``split=`` takes
``canonical_train``, ``canonical_test``, ``challenging_train``, ``challenging_test`` (looked up in ``splits_dir``,
default ``<root>/dataset_splits``) or the name of a folder below the root (``train``, ``test``); ``split_file=``
takes any such file. Suggested windows: the default period (`chronofuse.units.DEFAULT_PERIOD_US`).
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from chronofuse.datasets.base import IndexedSequence
from chronofuse.datasets.cache import cache_file
from chronofuse.datasets.labels_txt import read_coordinates, rows_to_boxes
from chronofuse.errors import InputError
from chronofuse.io import EventsReader, EventsWriter, make_events
from chronofuse.units import DEFAULT_PERIOD_US

CLASS_NAMES = ["drone"]
HEIGHT, WIDTH = 720, 1280
WINDOW_US = DEFAULT_PERIOD_US
LABELS_FILE = "coordinates.txt"
RAW_BATCH_BYTES = 8 << 20
#: HDF5 filter id of Prophesee's ECF codec (0x8ECF)
ECF_FILTER_ID = 36559
#: ``time_origin`` values ("sdk" is an alias of "metavision")
TIME_ORIGINS = ("metavision", "sdk", "raw", "first_event")
#: released split files below ``dataset_splits/`` (miccunifi/FRED)
SPLIT_FILES = {"canonical_train": "canonical/train_split.txt", "canonical_test": "canonical/test_split.txt",
               "challenging_train": "challenging/challenging_train_split.txt",
               "challenging_test": "challenging/challenging_test_split.txt"}
EXTRA_HINT = "pip install 'chronofuse-simbench[fred]'"
_PSEE_FIELDS = ("x", "y", "p", "t")


def _require(module: str, what: str):
    """Import an optional decoder; a missing one is a one-line `InputError` naming the extra."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(f"{what} needs the '{module}' package, which is not installed: {EXTRA_HINT}") from None


# -- EVT3 -------------------------------------------------------------------------------------------------------
def _read_header(path: Path) -> tuple[dict[str, str], int]:
    """The ``% key value`` header of a Prophesee RAW (or index) file (``% end`` closes it) and the byte offset
    where the data start."""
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
        return header, f.tell()


def raw_header(path: Path) -> dict[str, str]:
    """The ``% key value`` header lines of a Prophesee ``.raw`` file (``% end`` closes it)."""
    return _read_header(path)[0]


def _check_evt3(path: Path, header: dict[str, str]) -> None:
    evt = header.get("evt")
    fmt = header.get("format", "")
    if (evt is not None and not evt.startswith("3")) or (fmt and not fmt.upper().startswith("EVT3")):
        raise InputError(f"{path}: not an EVT 3.0 file (header says evt={evt!r}, format={fmt!r})")


def first_time_high(raw: Path, max_words: int = 1 << 20) -> int | None:
    """The 12-bit value of the first EVT3 TIME_HIGH word (type 0x8) of `raw`, or None if none in `max_words`."""
    _, offset = _read_header(raw)
    with open(raw, "rb") as f:
        f.seek(offset)
        data = f.read(2 * max_words)
    words = np.frombuffer(data[: len(data) // 2 * 2], "<u2")
    hits = np.flatnonzero((words >> 12) == 0x8)
    return int(words[hits[0]] & 0xFFF) if hits.size else None


def index_path(raw: Path) -> Path:
    """Metavision's index file of a RAW file: ``<raw>.tmp_index`` (openeb ``get_raw_file_index_path``)."""
    return raw.with_name(raw.name + ".tmp_index")


def metavision_time_shift(raw: Path) -> tuple[int, str, list[str]]:
    """The Metavision SDK's default timestamp shift of an EVT3 RAW file (µs), where it came from and warnings.

    From ``<raw>.tmp_index``'s ``% ts_shift_us`` when the index exists, states an integer shift and its ``% size``
    (if any) equals the RAW's byte size — the SDK rebuilds a stale index —; otherwise from the first TIME_HIGH
    ``h``: ``max(h - 1, 0) * 4096`` (openeb ``evt3_decoder.h``). Returns ``(shift_us, source, warnings)`` with
    source ``"tmp_index"``, ``"first_time_high"`` or ``"none"`` (no TIME_HIGH: shift 0).
    """
    warnings: list[str] = []
    th = first_time_high(raw)
    from_th = (max(th - 1, 0) << 12) if th is not None else None
    idx = index_path(raw)
    if idx.is_file():
        try:
            head, _ = _read_header(idx)
        except OSError:
            head = {}
        value, size = head.get("ts_shift_us"), head.get("size")
        try:
            shift = int(value) if value is not None else None
        except ValueError:
            shift = None
        if shift is None:
            warnings.append(f"{idx.name} has no valid ts_shift_us; shift from the first TIME_HIGH")
        elif size is not None and size.strip() != str(raw.stat().st_size):
            warnings.append(f"{idx.name} indexes {size} bytes, {raw.name} has {raw.stat().st_size} (stale index); "
                            f"shift from the first TIME_HIGH")
        else:
            if from_th is not None and shift != from_th:
                warnings.append(f"{idx.name} says ts_shift_us {shift}, the first TIME_HIGH gives {from_th}; "
                                f"the index is used (as the SDK does)")
            return shift, "tmp_index", warnings
    if from_th is None:
        return 0, "none", warnings
    return from_th, "first_time_high", warnings


def cache_path(raw: Path, cache_dir: str | Path | None = None) -> Path:
    """Cache file for a decoded ``.raw`` (depends on absolute path, size, mtime and the decoder version)."""
    evt3 = _require("evt3", "decoding FRED's EVT 3.0 events.raw")
    return cache_file(raw, f"{raw.parent.parent.name}-{raw.stem}", ".events.h5", f"evt3-{evt3.__version__}",
                      cache_dir)


def decode_evt3_to_h5(raw: Path, out: Path, height: int | None = None, width: int | None = None,
                      batch_bytes: int = RAW_BATCH_BYTES) -> Path:
    """Decode an EVT3 ``.raw`` into an ``events.h5`` (`chronofuse.io` layout, stored times), batch by batch,
    atomically."""
    evt3 = _require("evt3", "decoding FRED's EVT 3.0 events.raw")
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


# -- Prophesee HDF5 (ECF) ---------------------------------------------------------------------------------------
def is_prophesee_hdf5(path: Path) -> bool:
    """True when `path` opens as HDF5 with a ``/CD/events`` dataset (Prophesee's event file)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return isinstance(f.get("CD/events"), h5py.Dataset)
    except OSError:
        return False


def _attr_str(attrs, key: str) -> str | None:
    v = attrs.get(key)
    if v is None:
        return None
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, np.ndarray) and v.shape == ():
        v = v[()]
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)


def prophesee_hdf5_info(path: Path) -> dict[str, Any]:
    """Root attributes of a Prophesee HDF5 event file that matter here: ``geometry`` (width, height) and
    ``time_shift`` (µs, None when absent)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            geo, shift = _attr_str(f.attrs, "geometry"), _attr_str(f.attrs, "time_shift")
    except OSError as exc:
        raise InputError(f"{path}: cannot open as HDF5 (truncated or corrupt?): {exc}") from None
    size = None
    if geo:
        try:
            w, h = (int(v) for v in geo.lower().split("x"))
            size = (w, h)
        except ValueError:
            raise InputError(f"{path}: bad geometry attribute {geo!r} (expected WIDTHxHEIGHT)") from None
    try:
        ts = int(shift) if shift not in (None, "") else None
    except ValueError:
        raise InputError(f"{path}: bad time_shift attribute {shift!r} (expected an integer, µs)") from None
    return {"geometry": size, "time_shift": ts}


def _evlib_core():
    """evlib's compiled module (``evlib._evlib``), loaded without running ``evlib/__init__.py``.

    Importing the package itself imports torch, polars and OpenCV, sets ``HDF5_PLUGIN_PATH`` and re-registers
    hdf5plugin's filters (``evlib/visualization.py``), which fails while any Blosc dataset is open — as ours are
    while decoding. Only the Rust core is needed; it is put in ``sys.modules`` so a later ``import evlib`` reuses it.
    """
    what = "reading FRED's Prophesee HDF5 events (ECF-compressed /CD/events)"
    pkg = sys.modules.get("evlib", False)
    if pkg is None:  # import of evlib blocked
        raise InputError(f"{what} needs the 'evlib' package, which is not installed: {EXTRA_HINT}")
    if pkg is not False and getattr(pkg, "formats", None) is not None:
        return pkg
    core = sys.modules.get("evlib._evlib")
    if core is None:
        try:
            spec = importlib.util.find_spec("evlib")
        except (ImportError, ValueError):
            spec = None
        dirs = list(spec.submodule_search_locations or []) if spec is not None else []
        libs = [p for d in dirs for p in sorted(Path(d).glob("_evlib*"))
                if any(p.name.endswith(suf) for suf in importlib.machinery.EXTENSION_SUFFIXES)]
        if not libs:
            raise InputError(f"{what} needs the 'evlib' package, which is not installed: {EXTRA_HINT}")
        espec = importlib.util.spec_from_file_location("evlib._evlib", libs[0])
        try:
            core = importlib.util.module_from_spec(espec)
            espec.loader.exec_module(core)
        except ImportError as exc:
            raise InputError(f"{what}: the installed evlib does not load ({exc}): {EXTRA_HINT}") from None
        sys.modules["evlib._evlib"] = core
    return core


def _ecf_block_decoder() -> Callable[[bytes], np.ndarray]:
    """evlib's Rust ECF block decoder (``formats.test_prophesee_ecf_decode``) as ``bytes -> (n, 4) int64
    [x, y, p, t]``."""
    core = _evlib_core()
    fn = getattr(getattr(core, "formats", None), "test_prophesee_ecf_decode", None)
    if fn is None:
        raise InputError(f"the installed evlib has no ECF block decoder (formats.test_prophesee_ecf_decode); "
                         f"evlib>=0.13.2,<0.14 has it: {EXTRA_HINT}")

    def decode(block: bytes) -> np.ndarray:
        rows = fn(block, False)
        return np.asarray(rows, dtype=np.int64).reshape(-1, 4)

    return decode


def iter_prophesee_hdf5(path: Path, batch: int = 1 << 20) -> Iterator[np.ndarray]:
    """`EVENT_DTYPE` batches of a Prophesee HDF5 file's ``/CD/events``, in file order, stored times (µs).

    Reads through h5py when every filter of the dataset is available (uncompressed, or an ECF plugin installed);
    otherwise ECF chunks one by one through evlib's block decoder (module docstring). Each decoded chunk must hold
    exactly its share of the dataset's events. Raises `InputError` on a truncated or corrupt file.
    """
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise InputError(f"{path}: cannot open as HDF5 (truncated or corrupt?): {exc}") from None
    with f:
        ds = f.get("CD/events")
        names = getattr(getattr(ds, "dtype", None), "names", None) or ()
        if not isinstance(ds, h5py.Dataset) or ds.ndim != 1 or any(k not in names for k in _PSEE_FIELDS):
            raise InputError(f"{path}: not a Prophesee HDF5 event file (expected /CD/events with fields x, y, p, t)")
        n = int(ds.shape[0])
        plist = ds.id.get_create_plist()
        filters = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
        try:
            if all(h5py.h5z.filter_avail(fid) for fid in filters):
                for i in range(0, n, batch):
                    rec = ds[i:i + batch]
                    yield make_events(rec["t"].astype(np.int64), rec["x"], rec["y"], rec["p"] > 0)
                return
            if filters != [ECF_FILTER_ID] or ds.chunks is None:
                raise InputError(f"{path}: /CD/events uses HDF5 filters {filters} (only ECF {ECF_FILTER_ID} is read)")
            decode = _ecf_block_decoder()
            step = int(ds.chunks[0])
            raw_dtype = ds.dtype
            for off in range(0, n, step):
                want = min(step, n - off)
                mask, block = ds.id.read_direct_chunk((off,))
                if mask & 1:  # the optional ECF filter was skipped for this chunk: plain records
                    rec = np.frombuffer(block, raw_dtype, count=want)
                    yield make_events(rec["t"].astype(np.int64), rec["x"], rec["y"], rec["p"] > 0)
                    continue
                try:
                    a = decode(bytes(block))
                except Exception as exc:
                    raise InputError(f"{path}: ECF chunk at event {off} does not decode (corrupt?): {exc}") from None
                if a.shape[0] != want:
                    raise InputError(f"{path}: ECF chunk at event {off} holds {a.shape[0]} events, the dataset says "
                                     f"{want} (corrupt or truncated?)")
                if a.size and (a[:, 0].min() < 0 or a[:, 1].min() < 0 or a[:, 0].max() > 0xFFFF
                               or a[:, 1].max() > 0xFFFF):
                    raise InputError(f"{path}: ECF chunk at event {off} decodes to impossible coordinates (corrupt?)")
                yield make_events(a[:, 3], a[:, 0], a[:, 1], a[:, 2] > 0)
        except OSError as exc:
            raise InputError(f"{path}: cannot read /CD/events (corrupt or truncated?): {exc}") from None


def _evlib_tag() -> str:
    try:
        from importlib.metadata import version

        return f"evlib-{version('evlib')}"
    except Exception:
        return "evlib-none"


def decode_prophesee_hdf5_to_h5(src: Path, out: Path, height: int | None = None, width: int | None = None) -> Path:
    """Decode a Prophesee HDF5 event file into an ``events.h5`` (`chronofuse.io` layout, stored times), atomically."""
    info = prophesee_hdf5_info(src)
    w, h = info["geometry"] or (width or WIDTH, height or HEIGHT)
    h, w = int(height or h), int(width or w)
    out.parent.mkdir(parents=True, exist_ok=True)
    with EventsWriter(out, h, w) as wr:
        for ev in iter_prophesee_hdf5(src):
            try:
                wr.append(ev)
            except InputError as exc:
                raise InputError(f"{src}: decoded events are invalid (corrupt file?): {exc}") from None
    return out


# -- sequences --------------------------------------------------------------------------------------------------
def _has_events_group(path: Path) -> bool:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return "events" in f and "t" in f["events"]
    except OSError:
        return False


def _event_files(folder: Path) -> list[Path]:
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".tmp")
                  and p.suffix.lower() in (".h5", ".hdf5", ".raw"))


def find_events(seq_dir: Path) -> Path | None:
    """The events file of a FRED sequence folder (in ``Event/``, else the folder itself): an HDF5 with ``/events``
    (our layout), else a Prophesee HDF5 (``/CD/events``), else an EVT3 ``.raw`` (``events.raw`` first)."""
    for folder in (seq_dir / "Event", seq_dir):
        files = _event_files(folder)
        h5s = [p for p in files if p.suffix.lower() in (".h5", ".hdf5")]
        for p in h5s:
            if _has_events_group(p):
                return p
        for p in h5s:
            if is_prophesee_hdf5(p):
                return p
        raws = sorted((p for p in files if p.suffix.lower() == ".raw"), key=lambda p: p.name != "events.raw")
        if raws:
            return raws[0]
        if h5s:  # an HDF5 that opens as neither: let the reader report what is wrong with it
            return h5s[0]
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


def _cached_reader(src: Path, kind: str, cache_dir: str | Path | None, height: int | None,
                   width: int | None) -> EventsReader:
    if kind == "evt3":
        target = cache_path(src, cache_dir)
        if not target.is_file():
            decode_evt3_to_h5(src, target, height, width)
    else:
        target = cache_file(src, f"{src.parent.parent.name}-{src.stem}", ".events.h5",
                            f"psee-hdf5-v1|{_evlib_tag()}", cache_dir)
        if not target.is_file():
            decode_prophesee_hdf5_to_h5(src, target, height, width)
    return EventsReader(target)


def _open_events(ev_path: Path, time_origin: str, cache_dir: str | Path | None, height: int | None,
                 width: int | None) -> tuple[str, Any, int, str, list[str]]:
    """A reader of a FRED events file (EVT3 ``.raw`` and Prophesee HDF5 through the decoded cache, or our
    ``events.h5``) and its time origin: (source, reader, shift µs, where the shift comes from, warnings)."""
    warnings: list[str] = []
    shift, shift_source = 0, "none"
    if ev_path.suffix.lower() == ".raw":
        source = "evt3"
        reader = _cached_reader(ev_path, "evt3", cache_dir, height, width)
        if time_origin in ("metavision", "sdk"):
            shift, shift_source, warnings = metavision_time_shift(ev_path)
    elif not _has_events_group(ev_path) and (is_prophesee_hdf5(ev_path) or ev_path.suffix.lower() == ".hdf5"):
        source = "prophesee-hdf5"
        info = prophesee_hdf5_info(ev_path)
        reader = _cached_reader(ev_path, "hdf5", cache_dir, height, width)
        if time_origin in ("metavision", "sdk") and info["time_shift"] is not None:
            shift, shift_source = int(info["time_shift"]), "hdf5_time_shift"
    else:
        source = "h5"
        reader = EventsReader(ev_path, height=height or HEIGHT, width=width or WIDTH)
    if time_origin == "first_event":
        shift, shift_source = (int(reader.t_first), "first_event") if reader.num_events else (0, "none")
    if reader.num_events and shift > reader.t_first:
        warnings.append(f"time shift {shift} µs ({shift_source}) is after the first event ({reader.t_first} µs); "
                        f"events before it get negative times")
    return source, reader, int(shift), shift_source, warnings


def _shifted_readers(reader: Any, offset: int) -> tuple[Any, Any]:
    """`reader`'s read(t0, t1) and read_index(i0, i1) with times moved by −`offset` µs (stored time − offset)."""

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

    return read, read_index


def _class_names(class_map: dict[str, int] | None, class_names: list[str] | None) -> list[str]:
    """The class names of a sequence: given, ``["drone"]`` without a `class_map`, else the map's keys by id."""
    if class_names is not None:
        return list(class_names)
    if class_map is None:
        return list(CLASS_NAMES)
    n = max(class_map.values()) + 1 if class_map else 1
    return [", ".join(sorted(k for k, v in class_map.items() if v == i)) or str(i) for i in range(n)]


def open_sequence(path: Path, class_map: dict[str, int] | None = None, class_names: list[str] | None = None,
                  events: str | Path | None = None, cache_dir: str | Path | None = None,
                  labels_file: str = LABELS_FILE, time_origin: str = "metavision", height: int | None = None,
                  width: int | None = None) -> IndexedSequence:
    """Open a FRED sequence folder.

    Args:
        class_map: drone model name -> class id (case-insensitive); default: every model -> 0 (``drone``).
        class_names: names for the ids of `class_map` (default ``["drone"]``, or the map's keys by id).
        events: events file to use (default: `find_events`).
        cache_dir: where decoded ``.raw``/``.hdf5`` files are cached (default
            `chronofuse.datasets.cache.default_cache_dir`).
        labels_file: boxes file name inside the folder (``coordinates.txt``).
        time_origin: ``"metavision"`` (default; the SDK's timestamp shift, see the module docstring), ``"raw"``
            (stored times), ``"first_event"`` (time from the first event). ``"sdk"`` = ``"metavision"``.
        height, width: sensor size if the file does not state it (default 720, 1280).
    """
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: not a FRED sequence folder")
    if time_origin not in TIME_ORIGINS:
        raise InputError(f"time_origin must be one of {', '.join(TIME_ORIGINS)}, got {time_origin!r}")
    labels_path = path / labels_file
    rows = read_coordinates(labels_path)
    boxes = rows_to_boxes(rows, _class_mapper(class_map, labels_path))
    ev_path = Path(events) if events is not None else find_events(path)
    if ev_path is None:
        raise InputError(f"{path}: no events (expected Event/events.hdf5, Event/events.raw or an HDF5 with /events)")
    if not ev_path.is_file():
        raise InputError(f"{ev_path}: events file not found")
    source, reader, offset, shift_source, warnings = _open_events(ev_path, time_origin, cache_dir, height, width)
    read, read_index = _shifted_readers(reader, offset)
    models, counts = np.unique(np.asarray(rows.cls, dtype=object).astype(str), return_counts=True) \
        if len(rows) else (np.zeros(0, str), np.zeros(0, int))
    last_ev = reader.t_last - offset + 1 if reader.num_events else 0
    duration = max(last_ev, int(boxes["t"][-1]) + 1 if boxes.size else 0, 0)
    meta: dict[str, Any] = {"dataset": "fred", "source": source, "events_file": str(ev_path),
                            "window_us": WINDOW_US, "stride_us": WINDOW_US, "time_origin": time_origin,
                            "time_offset_us": offset, "time_shift_source": shift_source, "warnings": warnings,
                            "models": {str(m): int(c) for m, c in zip(models, counts)},
                            "class_map": dict(class_map) if class_map else None, "num_events": reader.num_events,
                            "first_event_us": int(reader.t_first) - offset if reader.num_events else None}
    if source != "h5":
        meta["cache_file"] = str(reader.path)
    return IndexedSequence(name=path.name, height=reader.height, width=reader.width, duration_us=duration,
                           labels=boxes, reader=read, meta=meta, class_names=_class_names(class_map, class_names),
                           path=path, closer=reader.close, num_events=reader.num_events, index_reader=read_index)


# -- layout checks and splits -----------------------------------------------------------------------------------
def read_split_file(path: str | Path) -> list[str]:
    """Sequence ids (or root-relative paths) listed in a split file: one per line (``9`` or ``9/``; blank lines and
    ``#`` comments ignored; ids may also be separated by commas or spaces)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: split file not found")
    names: list[str] = []
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        names.extend(tok.strip("/") for tok in line.replace(",", " ").split() if tok.strip("/"))
    if not names:
        raise InputError(f"{path}: split file lists no sequences")
    return names


#: folders that never hold a sequence (skipped when walking a dataset: they hold thousands of frames)
_PRUNE = {"Frames", "RGB", "PADDED_RGB", "RGB_YOLO", "Event_YOLO", "Removed_frames", "Event"}


def _walk(root: Path, labels_file: str) -> tuple[list[Path], list[Path], list[Path]]:
    """One pass over `root`: folders with `labels_file`, folders with ``Event/`` data but no labels, zip files."""
    seqs, orphans, zips = [], [], []
    for dirpath, dirnames, filenames in os.walk(root):
        d = Path(dirpath)
        if d.name.startswith(".tmp"):
            dirnames[:] = []
            continue
        has_event = "Event" in dirnames and (bool(_event_files(d / "Event")) or (d / "Event" / "Frames").is_dir())
        if labels_file in filenames:
            seqs.append(d)
        elif has_event:
            orphans.append(d)
        zips.extend(d / f for f in filenames if f.lower().endswith(".zip"))
        dirnames[:] = sorted(n for n in dirnames if n not in _PRUNE)
    return sorted(seqs), sorted(orphans), sorted(zips)


def _all_sequences(root: Path, labels_file: str) -> list[Path]:
    if (root / labels_file).is_file():
        return [root]
    seqs, orphans, zips = _walk(root, labels_file)
    if orphans:
        raise InputError(f"{orphans[0]}: has Event/ data but no {labels_file} "
                         f"({len(orphans)} such folder(s); incomplete download or unpacking?)")
    if not seqs and zips:
        z = zips[0]
        raise InputError(f"{root}: {len(zips)} .zip archive(s) (e.g. {z.relative_to(root)}) but no unpacked "
                         f"sequence: unzip each in place first (unzip -q {z.name} -d "
                         f"{(z.parent / z.stem).relative_to(root)})")
    return seqs


def split_file_for(root: Path, split: str, splits_dir: str | Path | None = None) -> Path | None:
    """The released split file named `split` (``canonical_train``, ..., also ``canonical/train``), or None."""
    key = split.strip().replace("/", "_").replace("-", "_").lower()
    if key not in SPLIT_FILES:
        return None
    base = Path(splits_dir) if splits_dir is not None else root / "dataset_splits"
    return base / SPLIT_FILES[key]


def find_sequences(root: Path, split_file: str | Path | None = None, split: str | None = None,
                   labels_file: str = LABELS_FILE, splits_dir: str | Path | None = None, **_options) -> list[Path]:
    """FRED sequence folders (holding ``coordinates.txt``) below `root`, optionally restricted to a split.

    Raises `InputError` for layouts that cannot be read: zips not unpacked, folders with ``Event/`` data but no
    ``coordinates.txt``, split names or ids that match nothing.
    """
    root = Path(root)
    if not root.exists():
        raise InputError(f"{root}: not found")
    if split is not None and split_file is None:
        cand = split_file_for(root, split, splits_dir)
        if cand is not None:
            if not cand.is_file():
                raise InputError(f"{cand}: split file not found (copy dataset_splits/ from the FRED repository "
                                 f"into {root}, or pass splits_dir= / --splits-dir)")
            split_file = cand
        else:
            folder = next((p for p in sorted(root.iterdir()) if p.is_dir() and p.name.lower() == split.lower()), None)
            if folder is None:
                raise InputError(f"{root}: split {split!r} not found (known: {', '.join(SPLIT_FILES)}, or a folder "
                                 f"such as train/ or test/)")
            return _all_sequences(folder, labels_file)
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
        if w in by_rel:
            out.append(by_rel[w])
        elif len(by_name.get(w, [])) == 1:
            out.append(by_name[w][0])
        elif w in by_name:
            raise InputError(f"{sf}: sequence name {w!r} is ambiguous under {root} ({len(by_name[w])} folders)")
        else:
            zipped = next((z for z in _walk(root, labels_file)[2] if z.stem == w), None)
            hint = f" ({zipped.relative_to(root)} is not unpacked)" if zipped is not None else ""
            raise InputError(f"{sf}: sequence {w!r} not found under {root}{hint}")
    return out


__all__ = ["CLASS_NAMES", "SPLIT_FILES", "TIME_ORIGINS", "cache_path", "decode_evt3_to_h5",
           "decode_prophesee_hdf5_to_h5", "find_events", "find_sequences", "first_time_high",
           "is_prophesee_hdf5", "iter_prophesee_hdf5", "metavision_time_shift", "open_sequence", "raw_header",
           "read_split_file"]
