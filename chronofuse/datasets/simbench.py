"""The `simbench` dataset format (docs/CONTRACTS.md "Dataset layout"): a sequence folder holding
``events.h5``, ``labels.npy`` and ``meta.json``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from chronofuse.classes import SYNTHETIC_CLASSES
from chronofuse.datasets.base import Sequence
from chronofuse.errors import InputError
from chronofuse.io import EventsReader, load_labels
from chronofuse.units import label_grid

__all__ = ["find_sequences", "open_sequence", "sequence_label_times"]



def open_sequence(path: Path) -> Sequence:
    """Open a simbench sequence folder."""
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: not a sequence folder")
    meta_path = path / "meta.json"
    meta = {}
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{meta_path}: invalid JSON ({exc})") from None
    reader = EventsReader(path / "events.h5")
    labels = load_labels(path / "labels.npy")
    duration = int(meta.get("duration_us", reader.duration_us))
    hz = meta.get("label_hz")
    return Sequence(name=path.name, height=reader.height, width=reader.width, duration_us=duration, labels=labels,
                    reader=reader.read, meta=meta, path=path,
                    class_names=list(meta.get("class_names", SYNTHETIC_CLASSES)),
                    closer=reader.close, label_times=label_grid(duration, float(hz)) if hz else None)


def find_sequences(root: Path, require: bool = False) -> list[Path]:
    """Every folder below `root` holding an ``events.h5`` and ``labels.npy`` (`require`: none → InputError)."""
    root = Path(root)
    if not root.exists():
        raise InputError(f"{root}: not found")
    if (root / "events.h5").is_file():
        return [root]
    found = sorted(p.parent for p in root.rglob("events.h5") if (p.parent / "labels.npy").is_file()
                   and not p.parent.name.startswith(".tmp"))
    if require and not found:
        raise InputError(f"{root}: no sequences (folders with events.h5 and labels.npy)")
    return found


def sequence_label_times(seq: Sequence) -> np.ndarray:
    """Ground-truth frame times of a simbench sequence (from ``meta.json``'s label_hz), or its label rows' times."""
    if seq.label_times is not None:
        return seq.label_times
    hz = seq.meta.get("label_hz")
    if hz:
        return label_grid(seq.duration_us, float(hz))
    return np.unique(seq.labels["t"])
