"""The streaming detector: RVT encoder → YOLOX PAFPN → (Cross-Time Fusion) → YOLOX head, with explicit state.

One call is one time step k: `outputs, state = model(x_k, state, is_first_k)`. The state holds the per-stage LSTM
(h, c) and, for fusion variants, the fusion cache = the *unfused* pyramid F_k (PAFPN outputs at the level strides:
8/16/32 px by default, 4/8/16 px with `ModelConfig.fpn_in_stages` (1, 2, 3)).
Elements flagged `is_first` start fresh: zero LSTM state and H_k = F_k (no past).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from chronofuse.models.config import VARIANTS, ModelConfig
from chronofuse.models.fusion import CrossTimeFusion
from chronofuse.models.losses import yolox_loss
from chronofuse.models.nms import batched_nms
from chronofuse.models.pafpn import PAFPN
from chronofuse.models.rvt import RVTEncoder
from chronofuse.models.yolox_head import YOLOXHead, anchor_grid
from chronofuse.padding import pad_to_multiple


@dataclass
class DetectorState:
    """Recurrent state after a step: `lstm` = one (h, c) pair (B, C_s, H/s, W/s) per encoder stage (4: strides
    4/8/16/32 px; 3 with `fpn_in_stages` (1, 2, 3)); `cache` = the unfused pyramid F_k (3 tensors at
    `Detector.level_strides`) for fusion variants, else None."""

    lstm: list[tuple[torch.Tensor, torch.Tensor]] | None = None
    cache: list[torch.Tensor] | None = None

    def detach(self) -> "DetectorState":
        """Same values, cut from the autograd graph (truncated BPTT)."""
        return DetectorState(
            None if self.lstm is None else [(h.detach(), c.detach()) for h, c in self.lstm],
            None if self.cache is None else [f.detach() for f in self.cache])

    def to(self, *args, **kwargs) -> "DetectorState":
        return DetectorState(
            None if self.lstm is None else [(h.to(*args, **kwargs), c.to(*args, **kwargs)) for h, c in self.lstm],
            None if self.cache is None else [f.to(*args, **kwargs) for f in self.cache])

    def select(self, index) -> "DetectorState":
        """The state of a subset of batch elements (index: int list, slice or bool/long tensor)."""
        return DetectorState(
            None if self.lstm is None else [(h[index], c[index]) for h, c in self.lstm],
            None if self.cache is None else [f[index] for f in self.cache])

    @property
    def batch_size(self) -> int | None:
        if self.lstm is not None:
            return self.lstm[0][0].shape[0]
        if self.cache is not None:
            return self.cache[0].shape[0]
        return None

    def cache_numel(self) -> int:
        return 0 if self.cache is None else sum(f.numel() for f in self.cache)


#: what the score column of `Detector.postprocess` holds: σ(obj)·max σ(cls) (ours, YOLOX's NMS score) or max σ(cls)
#: (RVT's evaluation: ``utils/evaluation/prophesee/io/box_loading.py`` stores ``class_confidence``)
SCORE_MODES: tuple[str, ...] = ("obj-cls", "cls")


def _mask_like(mask: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    return mask.view(-1, *([1] * (t.ndim - 1)))


class Detector(nn.Module):
    """RVT-style recurrent detector with an optional Cross-Time Fusion Module (see module docstring).

    Input x: (B, C_in = 20, H, W) float stacked histograms, raw event counts (0..10), as RVT feeds them (no
    normalisation; the stem's LayerNorm sets the scale). Any H, W work: the model zero-pads bottom/right to a
    multiple of `input_size_multiple` (64 for the presets: stride 32 × partition_split_32 2); the partition size for
    window/grid attention is (H_pad/64, W_pad/64) as in RVT, so keep one input size per model.

    Output: (B, A, 5 + C) per anchor, levels in `level_strides` order (8, 16, 32 px by default; 4, 8, 16 px with
    `fpn_in_stages` (1, 2, 3)), row-major over the padded map within a level, A = Σ_s H_pad/s · W_pad/s:
    [cx, cy, w, h] decoded box in input px, objectness logit, C class logits.
    """

    def __init__(self, cfg: ModelConfig, variant: str = "chronofuse", size: str | None = None) -> None:
        super().__init__()
        if variant not in VARIANTS:
            raise ValueError(f"unknown variant {variant!r}; choose from {sorted(VARIANTS)}")
        self.config = cfg
        self.size = size
        self.variant = variant
        self.uses_fusion, self.future_targets, residual = VARIANTS[variant]
        self.num_classes = cfg.num_classes
        #: set True for YOLOX's final no-augmentation epochs (adds the L1 box loss)
        self.use_l1 = False
        self.encoder = RVTEncoder(cfg)
        self.in_stages = tuple(cfg.fpn_in_stages)
        chans = cfg.level_channels
        #: channels and strides (input px per feature px) of the pyramid levels, finest first
        self.level_channels = chans
        self.level_strides = cfg.level_strides
        self.fpn = PAFPN(chans, cfg.fpn_depth, cfg.depthwise)
        self.fusion = CrossTimeFusion(chans, residual=residual, init=cfg.fusion_init) if self.uses_fusion else None
        self.head = YOLOXHead(cfg.num_classes, chans, self.level_strides, cfg.depthwise, hidden=cfg.head_width)
        self._anchor_hw: dict[int, tuple[int, int]] = {}

    # ------------------------------------------------------------------ geometry
    @property
    def input_size_multiple(self) -> int:
        return self.config.input_size_multiple

    def padded_size(self, height: int, width: int) -> tuple[int, int]:
        m = self.input_size_multiple
        return -(-height // m) * m, -(-width // m) * m

    def level_shapes(self, height: int, width: int) -> list[tuple[int, int, int]]:
        """(C, h, w) of each pyramid level (= fusion cache tensor) for an H×W input, without running the model."""
        hp, wp = self.padded_size(height, width)
        return [(c, hp // s, wp // s) for c, s in zip(self.level_channels, self.level_strides)]

    def fusion_cache_numel(self, height: int, width: int) -> int:
        """Values held in the fusion cache per batch element (0 for variants without fusion)."""
        if not self.uses_fusion:
            return 0
        return sum(c * h * w for c, h, w in self.level_shapes(height, width))

    def num_anchors(self, height: int, width: int) -> int:
        return sum(h * w for _, h, w in self.level_shapes(height, width))

    # ------------------------------------------------------------------ forward
    def forward(self, x: torch.Tensor, state: DetectorState | None = None,
                is_first: torch.Tensor | None = None) -> tuple[torch.Tensor, DetectorState]:
        if not isinstance(x, torch.Tensor) or x.ndim != 4 or x.shape[1] != self.config.input_channels \
                or not x.is_floating_point():
            raise ValueError(f"Detector: x must be a float (B, {self.config.input_channels}, H, W) tensor, got "
                             f"{getattr(x, 'dtype', type(x))} {tuple(getattr(x, 'shape', ()))}")
        bsz = x.shape[0]
        x = pad_to_multiple(x, self.input_size_multiple)
        hp, wp = x.shape[-2:]
        mask = None
        if is_first is not None:
            mask = torch.as_tensor(is_first, dtype=torch.bool, device=x.device).reshape(-1)
            if mask.numel() != bsz:
                raise ValueError(f"Detector: is_first has {mask.numel()} entries for a batch of {bsz}")
        lstm = None
        cache = None
        if state is not None:
            if state.batch_size not in (None, bsz):
                raise ValueError(f"Detector: state is for batch {state.batch_size}, input batch is {bsz}")
            lstm, cache = state.lstm, state.cache
            if lstm is not None and lstm[0][0].shape[-2:] != (hp // self.config.strides[0],
                                                              wp // self.config.strides[0]):
                raise ValueError("Detector: state was made for another input size")
            if mask is not None and lstm is not None:
                lstm = [(torch.where(_mask_like(mask, h), torch.zeros_like(h), h),
                         torch.where(_mask_like(mask, c), torch.zeros_like(c), c)) for h, c in lstm]
        feats, new_lstm = self.encoder(x, lstm)
        pyramid = self.fpn([feats[s - 1] for s in self.in_stages])
        if self.fusion is not None:
            if cache is None:
                past = pyramid
            elif mask is None:
                past = cache
            else:
                past = [torch.where(_mask_like(mask, f), f, h) for f, h in zip(pyramid, cache)]
            fused = self.fusion(past, pyramid)
        else:
            fused = pyramid
        outputs, _ = self.head(fused)
        self._anchor_hw[outputs.shape[1]] = (hp, wp)
        return outputs, DetectorState(new_lstm, pyramid if self.fusion is not None else None)

    # ------------------------------------------------------------------ training
    def anchor_grid_for(self, outputs: torch.Tensor, image_size: tuple[int, int] | None = None) -> torch.Tensor:
        """(A, 3) [gx, gy, stride] for `outputs`; the padded input size comes from `image_size` (H, W) or from the
        latest forward that produced this many anchors."""
        if image_size is not None:
            hp, wp = self.padded_size(*image_size)
        elif outputs.shape[1] in self._anchor_hw:
            hp, wp = self._anchor_hw[outputs.shape[1]]
        else:
            raise ValueError("loss: unknown input size for these outputs; pass image_size=(H, W)")
        hw = [(hp // s, wp // s) for s in self.level_strides]
        grid = anchor_grid(hw, self.level_strides, outputs.device, outputs.dtype)
        if grid.shape[0] != outputs.shape[1]:
            raise ValueError(f"loss: outputs have {outputs.shape[1]} anchors, a {hp}x{wp} input gives {grid.shape[0]}")
        return grid

    def loss(self, outputs: torch.Tensor, targets, valid: torch.Tensor | None = None,
             use_l1: bool | None = None, image_size: tuple[int, int] | None = None
             ) -> tuple[torch.Tensor, dict[str, float]]:
        """YOLOX loss with SimOTA. targets: B tensors (N_b, 5) [class_id, cx, cy, w, h] in input px;
        valid (B,) bool, False → no loss from that element. parts: loss, iou (×5), obj, cls, l1, num_fg."""
        grid = self.anchor_grid_for(outputs, image_size)
        return yolox_loss(outputs, grid, targets, self.num_classes, valid,
                          self.use_l1 if use_l1 is None else use_l1)

    # ------------------------------------------------------------------ inference
    @torch.no_grad()
    def postprocess(self, outputs: torch.Tensor, conf_threshold: float = 0.1, nms_threshold: float = 0.45,
                    max_det: int | None = 100, pre_nms_topk: int | None = 1000, score: str = "obj-cls"
                    ) -> list[torch.Tensor]:
        """B tensors (N, 6) [x, y, w, h (top-left, px), score, class_id].

        As RVT (YOLOX ``postprocess``): keep anchors with σ(obj)·max σ(cls) ≥ `conf_threshold`, class-wise NMS at
        `nms_threshold` ranked by σ(obj)·max σ(cls); rows in that order. `pre_nms_topk` (None: all) limits what NMS
        sees to the best by that score, `max_det` (None: no cap, as RVT) the rows returned. `score` (`SCORE_MODES`)
        is what the score column holds: ``obj-cls`` = σ(obj)·max σ(cls) (default), ``cls`` = max σ(cls), the
        ``class_confidence`` RVT's evaluation ranks by."""
        if not 0.0 <= conf_threshold <= 1.0 or not 0.0 <= nms_threshold <= 1.0 or \
                (max_det is not None and max_det < 1) or (pre_nms_topk is not None and pre_nms_topk < 1):
            raise ValueError("postprocess: thresholds must be in [0, 1], max_det and pre_nms_topk >= 1 or None")
        if score not in SCORE_MODES:
            raise ValueError(f"postprocess: score must be one of {SCORE_MODES}, got {score!r}")
        if outputs.ndim != 3 or outputs.shape[-1] != 5 + self.num_classes:
            raise ValueError(f"postprocess: outputs must be (B, A, {5 + self.num_classes}), got {tuple(outputs.shape)}")
        res = []
        for out in outputs.float():
            cls_conf, cls_id = torch.sigmoid(out[:, 5:]).max(dim=1)
            rank = torch.sigmoid(out[:, 4]) * cls_conf
            shown = rank if score == "obj-cls" else cls_conf
            keep = (rank >= conf_threshold).nonzero(as_tuple=True)[0]
            if pre_nms_topk is not None and keep.numel() > pre_nms_topk:
                keep = keep[torch.topk(rank[keep], pre_nms_topk).indices]
            box = out[keep, :4]
            xyxy = torch.cat((box[:, :2] - box[:, 2:] / 2, box[:, :2] + box[:, 2:] / 2), dim=1)
            k = batched_nms(xyxy, rank[keep], cls_id[keep], nms_threshold)[:max_det]
            sel = keep[k]
            det = torch.cat((xyxy[k, :2], box[k, 2:], shown[sel, None], cls_id[sel, None].to(out.dtype)), dim=1)
            res.append(det)
        return res
