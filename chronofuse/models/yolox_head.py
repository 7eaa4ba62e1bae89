"""YOLOX decoupled head (as in RVT: hidden width = 256 · C5/1024, `ModelConfig.head_width`).

Per level: 1×1 stem → two 3×3 convs → class logits; two 3×3 convs → box (4) and objectness (1). Output is the
concatenation over levels (in the order of `strides`, finest first: 8/16/32 px by default, row-major within a
level) of (B, A, 5 + C) rows [cx, cy, w, h (decoded, input px), objectness logit, class logits]: cx = (u + gx)·s,
w = exp(v)·s for stride s px.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from chronofuse.models.pafpn import BaseConv, make_conv


def anchor_grid(level_hw: list[tuple[int, int]], strides: tuple[int, ...], device: torch.device | None = None,
                dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """(A, 3) rows [gx, gy, stride] (grid cell indices and stride in px) for levels of the given sizes."""
    rows = []
    for (h, w), s in zip(level_hw, strides):
        yv, xv = torch.meshgrid(torch.arange(h, device=device, dtype=dtype),
                                torch.arange(w, device=device, dtype=dtype), indexing="ij")
        rows.append(torch.stack((xv.reshape(-1), yv.reshape(-1), torch.full((h * w,), float(s), device=device,
                                                                            dtype=dtype)), dim=1))
    return torch.cat(rows, dim=0)


class YOLOXHead(nn.Module):
    def __init__(self, num_classes: int, in_channels: tuple[int, ...], strides: tuple[int, ...] = (8, 16, 32),
                 depthwise: bool = False, prior_prob: float = 0.01, hidden: int | None = None) -> None:
        """`in_channels`, `strides` (px): one per level, finest first; `hidden`: the head width (None: YOLOX's
        256 · in_channels[-1] / 1024)."""
        super().__init__()
        if len(in_channels) != len(strides):
            raise ValueError(f"YOLOXHead: {len(in_channels)} levels of channels, {len(strides)} strides")
        self.num_classes = num_classes
        self.strides = tuple(strides)
        hidden = int(256 * in_channels[-1] / 1024) if hidden is None else int(hidden)
        conv = make_conv(depthwise)
        self.stems = nn.ModuleList([BaseConv(c, hidden, 1) for c in in_channels])
        self.cls_convs = nn.ModuleList([nn.Sequential(conv(hidden, hidden, 3), conv(hidden, hidden, 3))
                                        for _ in in_channels])
        self.reg_convs = nn.ModuleList([nn.Sequential(conv(hidden, hidden, 3), conv(hidden, hidden, 3))
                                        for _ in in_channels])
        self.cls_preds = nn.ModuleList([nn.Conv2d(hidden, num_classes, 1) for _ in in_channels])
        self.reg_preds = nn.ModuleList([nn.Conv2d(hidden, 4, 1) for _ in in_channels])
        self.obj_preds = nn.ModuleList([nn.Conv2d(hidden, 1, 1) for _ in in_channels])
        bias = -math.log((1 - prior_prob) / prior_prob)   # focal-loss prior, as YOLOX
        for m in list(self.cls_preds) + list(self.obj_preds):
            nn.init.constant_(m.bias, bias)

    def forward(self, feats: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """Pyramid → (outputs (B, A, 5 + C), grid (A, 3) [gx, gy, stride])."""
        outs = []
        hw = []
        for k, x in enumerate(feats):
            x = self.stems[k](x)
            reg_feat = self.reg_convs[k](x)
            o = torch.cat((self.reg_preds[k](reg_feat), self.obj_preds[k](reg_feat),
                           self.cls_preds[k](self.cls_convs[k](x))), dim=1)
            hw.append((o.shape[2], o.shape[3]))
            outs.append(o.flatten(2))
        raw = torch.cat(outs, dim=2).permute(0, 2, 1)
        grid = anchor_grid(hw, self.strides, raw.device, raw.dtype)
        s = grid[:, 2:3]
        xy = (raw[..., 0:2] + grid[:, 0:2]) * s
        wh = torch.exp(raw[..., 2:4]) * s
        return torch.cat((xy, wh, raw[..., 4:]), dim=-1), grid
