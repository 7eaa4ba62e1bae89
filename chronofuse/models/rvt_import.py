"""RVT interop: the checkpoints of RVT's own code (uzh-rpg/RVT, `YoloXDetector`) in our `Detector`, and back.

```python
from chronofuse.models import from_rvt_state_dict, read_rvt_checkpoint
model = from_rvt_state_dict(read_rvt_checkpoint("rvt-t.ckpt"), "tiny", partition_split_32=1).eval()  # Gen1
```

RVT's LightningModule holds the detector as ``mdl``, so its checkpoints are ``{"state_dict": {"mdl.<key>": tensor},
...}``; plain state dicts (with or without the ``mdl.`` prefix) are accepted too. Both networks have the same
tensors one to one with equal shapes; the names map as (RVT → ours):

    backbone.stages.S.downsample_cf2cl.*          → encoder.stages.S.downsample.*
    backbone.stages.S.att_blocks.B.att_window.*   → encoder.stages.S.blocks.(2B).*     (window attention)
    backbone.stages.S.att_blocks.B.att_grid.*     → encoder.stages.S.blocks.(2B+1).*   (grid attention)
        … .self_attn.* → .attn.*   … .ls1.gamma → .ls1   … .mlp.net.0.0.* → .mlp.0.*   … .mlp.net.2.* → .mlp.2.*
    backbone.stages.S.lstm.conv1x1.*              → encoder.stages.S.lstm.conv1x1.*
    fpn.*                                         → fpn.*
    yolox_head.*                                  → head.*

and one layout differs: RVT's ``SelfAttentionCl`` reads the ``qkv`` rows per head (``view(B, N, heads, 3·dh)``,
then q | k | v within a head), ours as all q, all k, all v (``view(N, T, 3, heads, dh)``); the rows of ``qkv.weight``
and ``qkv.bias`` are permuted on import (`qkv_permutation`) and back on export. Head dim is not visible in the
shapes (RVT-small uses 24, the others 32): it comes from the size preset.

RVT's Gen1 experiments set ``partition_split_32: 1`` (attention partition (8, 10) at 256×320), its 1 Mpx ones keep
the default 2: pass the one the checkpoint was trained with (`ModelConfig.partition_split_32`). RVT's PAFPN reads
stages 2–4: a model with another `ModelConfig.fpn_in_stages` has no RVT counterpart, and both directions refuse it
(`RVT_FPN_IN_STAGES`).
"""

from __future__ import annotations

import contextlib
import io
import os
import pickle
import re
import types
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from chronofuse.errors import InputError
from chronofuse.models.config import MODEL_SIZES, ModelConfig

if TYPE_CHECKING:
    from chronofuse.models.detector import Detector

#: prefix of the detector's keys in RVT's Lightning checkpoints (`modules/detection.py`: ``self.mdl``)
RVT_MODULE_PREFIX = "mdl."
#: the encoder stages RVT's PAFPN reads (``fpn.in_stages``: 2, 3, 4), the only `ModelConfig.fpn_in_stages` with an RVT
#: counterpart
RVT_FPN_IN_STAGES = (2, 3, 4)

# (RVT pattern, our replacement) applied in order to the key without the module prefix
_RVT_TO_OURS: list[tuple[re.Pattern, Any]] = [
    (re.compile(r"^backbone\.stages\.(\d+)\.downsample_cf2cl\.(conv\.weight|norm\.weight|norm\.bias)$"),
     lambda m: f"encoder.stages.{m[1]}.downsample.{m[2]}"),
    (re.compile(r"^backbone\.stages\.(\d+)\.att_blocks\.(\d+)\.att_(window|grid)\.(.+)$"),
     lambda m: f"encoder.stages.{m[1]}.blocks.{2 * int(m[2]) + (m[3] == 'grid')}.{_block_leaf(m[4])}"),
    (re.compile(r"^backbone\.stages\.(\d+)\.lstm\.conv1x1\.(weight|bias)$"),
     lambda m: f"encoder.stages.{m[1]}.lstm.conv1x1.{m[2]}"),
    (re.compile(r"^fpn\.(.+)$"), lambda m: f"fpn.{m[1]}"),
    (re.compile(r"^yolox_head\.(.+)$"), lambda m: f"head.{m[1]}"),
]
_BLOCK_LEAVES = {"norm1.weight": "norm1.weight", "norm1.bias": "norm1.bias",
                 "self_attn.qkv.weight": "attn.qkv.weight", "self_attn.qkv.bias": "attn.qkv.bias",
                 "self_attn.proj.weight": "attn.proj.weight", "self_attn.proj.bias": "attn.proj.bias",
                 "ls1.gamma": "ls1", "ls2.gamma": "ls2", "norm2.weight": "norm2.weight", "norm2.bias": "norm2.bias",
                 "mlp.net.0.0.weight": "mlp.0.weight", "mlp.net.0.0.bias": "mlp.0.bias",
                 "mlp.net.2.weight": "mlp.2.weight", "mlp.net.2.bias": "mlp.2.bias"}
_OURS_TO_RVT_LEAVES = {v: k for k, v in _BLOCK_LEAVES.items()}


def _block_leaf(leaf: str) -> str:
    if leaf not in _BLOCK_LEAVES:
        raise KeyError(leaf)
    return _BLOCK_LEAVES[leaf]


def rvt_key_to_ours(key: str) -> str | None:
    """Our name of RVT detector key `key` (no ``mdl.`` prefix), or None if it is not part of the detector we
    build (e.g. RVT's ``mask_token`` of token masking, off in all released configs)."""
    for pat, rep in _RVT_TO_OURS:
        m = pat.match(key)
        if m:
            try:
                return rep(m)
            except KeyError:
                return None
    return None


def ours_key_to_rvt(key: str) -> str | None:
    """RVT's name of our key `key` (None for tensors RVT has no counterpart of: the Cross-Time Fusion Module)."""
    m = re.match(r"^encoder\.stages\.(\d+)\.(downsample|blocks\.(\d+)|lstm)\.(.+)$", key)
    if m:
        s, part, blk, leaf = m[1], m[2], m[3], m[4]
        if part == "downsample":
            return f"backbone.stages.{s}.downsample_cf2cl.{leaf}"
        if part == "lstm":
            return f"backbone.stages.{s}.lstm.{leaf}"
        b = int(blk)
        if leaf not in _OURS_TO_RVT_LEAVES:
            return None
        kind = "grid" if b % 2 else "window"
        return f"backbone.stages.{s}.att_blocks.{b // 2}.att_{kind}.{_OURS_TO_RVT_LEAVES[leaf]}"
    if key.startswith("fpn."):
        return key
    if key.startswith("head."):
        return "yolox_head." + key[len("head."):]
    return None


def qkv_permutation(dim: int, dim_head: int) -> torch.Tensor:
    """Row order that turns RVT's qkv rows into ours: ``ours = rvt[perm]`` (int64, length 3·dim).

    RVT row h·3·dh + j·dh + d (head h, j = q/k/v, channel d) is our row j·dim + h·dh + d."""
    if dim % dim_head:
        raise InputError(f"attention width {dim} is not a multiple of the head dim {dim_head}")
    heads = dim // dim_head
    ours = torch.arange(3 * dim).view(3, heads, dim_head)            # [j, h, d] -> our row
    rvt = torch.arange(3 * dim).view(heads, 3, dim_head)             # [h, j, d] -> RVT row
    perm = torch.empty(3 * dim, dtype=torch.long)
    perm[ours.reshape(-1)] = rvt.permute(1, 0, 2).reshape(-1)
    return perm


def unwrap_rvt_state_dict(obj: Any) -> dict[str, torch.Tensor]:
    """The detector tensors of an RVT checkpoint object: a Lightning checkpoint ``{"state_dict": {...}}`` or a plain
    state dict, keys with or without the ``mdl.`` prefix (removed). InputError for anything else."""
    sd = obj.get("state_dict", obj) if isinstance(obj, dict) else obj
    if not isinstance(sd, dict) or not sd:
        raise InputError("RVT checkpoint: expected a Lightning checkpoint with 'state_dict' or a state dict")
    out: dict[str, torch.Tensor] = {}
    for k, v in sd.items():
        if not isinstance(k, str) or not isinstance(v, torch.Tensor):
            raise InputError(f"RVT checkpoint: entry {k!r} is not a named tensor")
        out[k[len(RVT_MODULE_PREFIX):] if k.startswith(RVT_MODULE_PREFIX) else k] = v
    return out


def is_rvt_state_dict(obj: Any) -> bool:
    """True if `obj` looks like an RVT checkpoint (has RVT's ``backbone.`` / ``yolox_head.`` detector keys)."""
    sd = obj.get("state_dict", obj) if isinstance(obj, dict) else None
    if not isinstance(sd, dict):
        return False
    keys = [k[len(RVT_MODULE_PREFIX):] if isinstance(k, str) and k.startswith(RVT_MODULE_PREFIX) else k for k in sd]
    return any(isinstance(k, str) and k.startswith("backbone.stages.") for k in keys) and \
        any(isinstance(k, str) and k.startswith("yolox_head.") for k in keys)


def _rename(sd: dict[str, torch.Tensor]) -> dict[str, tuple[str, torch.Tensor]]:
    """our key -> (RVT key, tensor); InputError naming the first key that is not part of the detector."""
    out: dict[str, tuple[str, torch.Tensor]] = {}
    for k, v in sd.items():
        ours = rvt_key_to_ours(k)
        if ours is None:
            raise InputError(f"RVT checkpoint: unknown key {k!r} (not part of RVT's MaxViT-RNN + YOLOX detector)")
        out[ours] = (k, v)
    return out


def _is_qkv(key: str) -> bool:
    return key.endswith("attn.qkv.weight") or key.endswith("attn.qkv.bias")


def convert_rvt_state_dict(state_dict: Any, dim_head: int) -> dict[str, torch.Tensor]:
    """RVT detector tensors → our names and qkv layout (`dim_head`: the attention head dim, 32 for RVT-tiny/base,
    24 for RVT-small). InputError naming the first key that is not part of the detector."""
    out: dict[str, torch.Tensor] = {}
    for ours, (k, v) in _rename(unwrap_rvt_state_dict(state_dict)).items():
        if _is_qkv(ours):
            if v.shape[0] % 3 or (v.shape[0] // 3) % dim_head:
                raise InputError(f"RVT checkpoint: {k} has shape {tuple(v.shape)}, not 3 x a multiple of the head "
                                 f"dim {dim_head}")
            v = v[qkv_permutation(v.shape[0] // 3, dim_head)]
        out[ours] = v
    return out


def to_rvt_state_dict(model: torch.nn.Module, prefix: str = RVT_MODULE_PREFIX) -> dict[str, torch.Tensor]:
    """Our detector's tensors in RVT's names and qkv layout, each key prefixed with `prefix` (RVT's Lightning
    ``state_dict``: ``mdl.``). The Cross-Time Fusion Module has no RVT counterpart and is left out."""
    _require_rvt_pyramid(model.config)
    dim_head = int(model.config.dim_head)
    out: dict[str, torch.Tensor] = {}
    for k, v in model.state_dict().items():
        rk = ours_key_to_rvt(k)
        if rk is None:
            continue
        if _is_qkv(k):
            inv = torch.argsort(qkv_permutation(v.shape[0] // 3, dim_head))
            v = v[inv]
        out[prefix + rk] = v.detach().clone()
    return out


def _require_rvt_pyramid(cfg: ModelConfig) -> None:
    """InputError unless the PAFPN reads RVT's stages (`RVT_FPN_IN_STAGES`)."""
    if tuple(cfg.fpn_in_stages) != RVT_FPN_IN_STAGES:
        raise InputError(f"RVT interop: RVT's PAFPN reads stages {RVT_FPN_IN_STAGES}; a model with fpn_in_stages "
                         f"{tuple(cfg.fpn_in_stages)} has no RVT counterpart")


def _expected_shapes(cfg: ModelConfig, variant: str) -> dict[str, tuple[int, ...]]:
    from chronofuse.models.detector import Detector

    with torch.device("meta"):
        model = Detector(cfg, variant=variant)
    return {k: tuple(v.shape) for k, v in model.state_dict().items()}


def _fitting_size(key: str, shape: tuple[int, ...], cfg: ModelConfig, variant: str) -> str | None:
    import dataclasses

    for name, preset in MODEL_SIZES.items():
        c = dataclasses.replace(cfg, embed_dim=preset.embed_dim, dim_head=preset.dim_head,
                                fpn_depth=preset.fpn_depth)
        try:
            if _expected_shapes(c, variant).get(key) == shape:
                return name
        except ValueError:
            continue
    return None


def from_rvt_state_dict(state_dict: Any, size: str, partition_split_32: int = 2, variant: str = "rvt",
                        num_classes: int | None = None, **overrides: Any) -> "Detector":
    """Our `Detector` computing RVT's function, from RVT's weights.

    Args:
        state_dict: RVT's Lightning checkpoint dict (``{"state_dict": {"mdl.<key>": tensor}}``) or a plain state
            dict (keys with or without ``mdl.``), e.g. from `read_rvt_checkpoint`.
        size: our size preset of RVT's model config: ``tiny``, ``small``, ``base`` (``nano`` too).
        partition_split_32: RVT's ``partition_split_32`` (Gen1 experiments 1, 1 Mpx 2).
        variant: ``rvt`` (default) or another variant; fusion variants keep their fusion layers freshly initialised
            (identity at init), as when ChronoFuse is fine-tuned from RVT.
        num_classes: None → from the checkpoint's class head (Gen1 2, 1 Mpx 3).
        overrides: further `ModelConfig` fields (e.g. ``embed_dim``, ``dim_head`` of a reduced-width model).

    Returns the model in training mode, like `build_model`; call ``.eval()`` before inference.
    Raises `InputError` (one line, naming the key) for a key that is not part of RVT's detector, a detector key the
    checkpoint lacks, or a shape that does not fit `size` (saying which preset it fits, if any); and for an
    ``fpn_in_stages`` override other than RVT's (2, 3, 4).
    """
    from chronofuse.models.config import get_config
    from chronofuse.models.detector import Detector

    sd = unwrap_rvt_state_dict(state_dict)
    stem = sd.get("backbone.stages.0.downsample_cf2cl.conv.weight")
    cls0 = sd.get("yolox_head.cls_preds.0.weight")
    if stem is None or cls0 is None:
        missing = "backbone.stages.0.downsample_cf2cl.conv.weight" if stem is None else "yolox_head.cls_preds.0.weight"
        raise InputError(f"RVT checkpoint: missing key {missing!r}")
    if num_classes is None:
        num_classes = int(cls0.shape[0])
    overrides.setdefault("input_channels", int(stem.shape[1]))
    try:
        cfg = get_config(size, num_classes, partition_split_32=partition_split_32, **overrides)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    _require_rvt_pyramid(cfg)
    try:
        model = Detector(cfg, variant=variant, size=size)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    renamed = _rename(sd)
    own = model.state_dict()
    for k, (rk, v) in renamed.items():
        want = tuple(own[k].shape) if k in own else None
        if want != tuple(v.shape):
            fits = _fitting_size(k, tuple(v.shape), cfg, variant)
            hint = f"it fits size {fits}" if fits else "it fits no size preset"
            what = f"expects {want}" if want is not None else "has no such tensor"
            raise InputError(f"RVT checkpoint: {rk} has shape {tuple(v.shape)}, size {size} {what} ({hint})")
    for k in own:
        rk = ours_key_to_rvt(k)
        if rk is not None and k not in renamed:
            raise InputError(f"RVT checkpoint: missing key {rk!r} (size {size})")
    ours = convert_rvt_state_dict(sd, cfg.dim_head)
    model.load_state_dict(ours, strict=False)
    return model


# ---------------------------------------------------------------------------------------------- reading files
class _Unavailable:
    """Stands in for a pickled object whose class is not importable or not allowed here (e.g. omegaconf's DictConfig
    or Lightning callbacks in a checkpoint's metadata): takes any arguments and state, does nothing."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        pass

    def __setitem__(self, key: Any, value: Any) -> None:
        pass

    def append(self, value: Any) -> None:
        pass

    def extend(self, values: Any) -> None:
        pass


_SAFE_BUILTINS = {"dict", "list", "tuple", "set", "frozenset", "int", "float", "complex", "bool", "str", "bytes",
                  "bytearray", "slice", "range"}


class _MetadataTolerantUnpickler(pickle.Unpickler):
    """Resolves torch's tensor/storage rebuild globals, builtin containers and OrderedDict; everything else (other
    packages' classes and any function) becomes an inert `_Unavailable`, so nothing foreign is imported or run."""

    def find_class(self, module: str, name: str) -> Any:
        if module == "collections" and name == "OrderedDict" or module == "builtins" and name in _SAFE_BUILTINS:
            return super().find_class(module, name)
        if module == "torch" or module.startswith("torch."):
            try:
                obj = super().find_class(module, name)
            except (ImportError, AttributeError):
                obj = None
            if obj is not None and (isinstance(obj, (type, torch.dtype)) or name.startswith("_rebuild")):
                return obj
        return type(name, (_Unavailable,), {"__module__": "chronofuse.models.rvt_import._unavailable"})


_tolerant_pickle = types.ModuleType("chronofuse_tolerant_pickle")
_tolerant_pickle.Unpickler = _MetadataTolerantUnpickler  # type: ignore[attr-defined]
_tolerant_pickle.load = lambda f, **kw: _MetadataTolerantUnpickler(f, **kw).load()  # type: ignore[attr-defined]
_tolerant_pickle.__dict__["UnpicklingError"] = pickle.UnpicklingError


def load_torch_file(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> Any:
    """`torch.load` of a foreign checkpoint: ``weights_only=True`` first; if its metadata holds objects that this is
    not allowed to rebuild (RVT's Lightning checkpoints may), a restricted unpickler keeps the tensors and replaces
    the rest with inert stand-ins. InputError for a missing or unreadable file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: checkpoint not found")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError:
        pass
    except Exception as exc:
        raise InputError(f"{path}: cannot read checkpoint (corrupt or truncated?): {type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''}") from None
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            return torch.load(path, map_location=map_location, weights_only=False, pickle_module=_tolerant_pickle)
    except Exception as exc:
        raise InputError(f"{path}: cannot read checkpoint: {type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''}") from None


def read_rvt_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """The detector tensors (RVT's names, no ``mdl.`` prefix) of an RVT checkpoint file, e.g. RVT's released
    ``rvt-t.ckpt``. InputError for a missing, unreadable or non-RVT file."""
    obj = load_torch_file(path, map_location)
    if not is_rvt_state_dict(obj):
        raise InputError(f"{path}: not an RVT checkpoint (no 'backbone.stages.*' and 'yolox_head.*' tensors)")
    try:
        return unwrap_rvt_state_dict(obj)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
