"""The checkpoint file of a ChronoFuse run: one ``torch.save`` dict tagged ``format: "chronofuse.train/1"``, written
atomically; what it holds is listed in `chronofuse.train.checkpoint`. Neutral (no training code), so inference and
evaluation read checkpoints without importing `chronofuse.train`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from chronofuse.errors import InputError
from chronofuse.fileio import atomic_path

__all__ = ["FORMAT", "read_checkpoint", "save_checkpoint"]

FORMAT = "chronofuse.train/1"


def save_checkpoint(path: str | os.PathLike, ckpt: dict[str, Any]) -> Path:
    """Write `ckpt` (adds the format tag) atomically to `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ckpt = {"format": FORMAT, **ckpt}
    tmp = atomic_path(path)
    try:
        torch.save(ckpt, tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def read_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a training checkpoint; `InputError` for a missing, corrupt or foreign file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: checkpoint not found")
    try:
        # our own files: they hold numpy RNG states and dataclasses, so full unpickling is needed
        ckpt = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as exc:
        raise InputError(f"{path}: cannot read checkpoint (corrupt or truncated?): {type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''}") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT or "model" not in ckpt:
        raise InputError(f"{path}: not a chronofuse training checkpoint (format {FORMAT})")
    return ckpt
