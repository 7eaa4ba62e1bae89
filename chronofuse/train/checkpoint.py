"""Training checkpoints: one ``torch.save`` file, written atomically (temporary name + rename; the format itself is
`chronofuse.checkpoint`). This module adds what only training needs: RNG states and partial weight loading.

Contents (a dict)::

    format        "chronofuse.train/1"
    step          optimizer steps done
    train_config  TrainConfig.to_dict()
    model         model state_dict (unwrapped from DDP); model_info {size, variant, num_classes, config}
                  (config: `ModelConfig.to_dict()`, partition_split_32 included; a file without it loads with 2)
    optimizer     AdamW state_dict;  scheduler  OneCycleLR state_dict
    world_size    processes of the run
    ranks         per rank: {"rng": python/numpy/torch(/cuda) RNG states, "sampler": MixedBatcher.state_dict(),
                  "stream_state": the detached recurrent DetectorState carried into the next batch (CPU)}
    best_val      best value so far of the selection metric (`TrainConfig.select`: val_loss or val_sAP), or None
    versions      {"torch": torch.__version__}
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import torch

from chronofuse.checkpoint import FORMAT
from chronofuse.errors import InputError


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


def load_matching_weights(model: torch.nn.Module, state_dict: dict[str, torch.Tensor]) -> tuple[int, int, int]:
    """Copy every tensor whose name and shape match (e.g. an rvt checkpoint into a chronofuse model: the fusion
    module stays freshly initialised). Returns (loaded, skipped, missing) counts."""
    own = model.state_dict()
    take = {k: v for k, v in state_dict.items() if k in own and own[k].shape == v.shape}
    model.load_state_dict(take, strict=False)
    return len(take), len(state_dict) - len(take), len(own) - len(take)


def read_init_weights(path: str, dim_head: int) -> tuple[dict[str, torch.Tensor], str]:
    """Weights for ``train --init``: (state dict in our names, "chronofuse" | "rvt").

    Takes a ChronoFuse checkpoint (its ``model``) or one of RVT's own checkpoints (Lightning ``.ckpt`` or state dict;
    converted by `chronofuse.models.rvt_import.convert_rvt_state_dict` with the head dim `dim_head` of the model
    being trained). InputError for anything else."""
    from chronofuse.models.rvt_import import convert_rvt_state_dict, is_rvt_state_dict, load_torch_file

    obj = load_torch_file(path)
    if isinstance(obj, dict) and obj.get("format") == FORMAT and isinstance(obj.get("model"), dict):
        return obj["model"], "chronofuse"
    if is_rvt_state_dict(obj):
        try:
            return convert_rvt_state_dict(obj, dim_head), "rvt"
        except InputError as exc:
            raise InputError(f"{path}: {exc}") from None
    raise InputError(f"{path}: neither a chronofuse checkpoint (format {FORMAT}) nor an RVT checkpoint")
