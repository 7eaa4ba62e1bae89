"""Training checkpoints: one ``torch.save`` file, written atomically (temporary name + rename).

Contents (a dict)::

    format        "chronofuse.train/1"
    step          optimizer steps done
    train_config  TrainConfig.to_dict()
    model         model state_dict (unwrapped from DDP); model_info {size, variant, num_classes}
    optimizer     AdamW state_dict;  scheduler  OneCycleLR state_dict
    world_size    processes of the run
    ranks         per rank: {"rng": python/numpy/torch(/cuda) RNG states, "sampler": MixedBatcher.state_dict(),
                  "stream_state": the detached recurrent DetectorState carried into the next batch (CPU)}
    best_val      best validation loss so far (future targets) or None
    versions      torch / chronofuse versions
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from chronofuse.errors import InputError
from chronofuse.io import atomic_path

FORMAT = "chronofuse.train/1"


def rng_state() -> dict[str, Any]:
    """Global RNG states: python, numpy legacy, torch CPU (and CUDA when available)."""
    st = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        st["cuda"] = torch.cuda.get_rng_state_all()
    return st


def set_rng_state(st: dict[str, Any]) -> None:
    random.setstate(st["python"])
    np.random.set_state(st["numpy"])
    torch.set_rng_state(st["torch"])
    if "cuda" in st and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(st["cuda"])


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
    except Exception as exc:  # noqa: BLE001 - torch raises many types for corrupt files
        raise InputError(f"{path}: cannot read checkpoint (corrupt or truncated?): {type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''}") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT or "model" not in ckpt:
        raise InputError(f"{path}: not a chronofuse training checkpoint (format {FORMAT})")
    return ckpt


def load_matching_weights(model: torch.nn.Module, state_dict: dict[str, torch.Tensor]) -> tuple[int, int, int]:
    """Copy every tensor whose name and shape match (e.g. an rvt checkpoint into a chronofuse model: the fusion
    module stays freshly initialised). Returns (loaded, skipped, missing) counts."""
    own = model.state_dict()
    take = {k: v for k, v in state_dict.items() if k in own and own[k].shape == v.shape}
    model.load_state_dict(take, strict=False)
    return len(take), len(state_dict) - len(take), len(own) - len(take)
