"""YOLOX PAFPN (Ge et al., "YOLOX: Exceeding YOLO Series in 2021") over three consecutive encoder stages.

RVT's: stages 2–4 → the pyramid F = (P3, P4, P5) at strides 8/16/32 px with the channels of those stages (2E, 4E, 8E
for embed dim E). With `ModelConfig.fpn_in_stages` (1, 2, 3): stages 1–3 → levels at strides 4/8/16 px with E, 2E,
4E channels (the same layers, YOLOX's names kept). Each level has twice the stride of the previous one. This pyramid
is what the Cross-Time Fusion Module fuses and what the head consumes.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class BaseConv(nn.Module):
    """Conv (same padding, no bias) → BatchNorm → SiLU."""

    def __init__(self, cin: int, cout: int, ksize: int, stride: int = 1, groups: int = 1) -> None:
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, ksize, stride, (ksize - 1) // 2, groups=groups, bias=False)
        self.bn = nn.BatchNorm2d(cout)
        self.act = nn.SiLU()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))


class DWConv(nn.Module):
    """Depthwise BaseConv → pointwise BaseConv."""

    def __init__(self, cin: int, cout: int, ksize: int, stride: int = 1) -> None:
        super().__init__()
        self.dconv = BaseConv(cin, cin, ksize, stride, groups=cin)
        self.pconv = BaseConv(cin, cout, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pconv(self.dconv(x))


def make_conv(depthwise: bool):
    return DWConv if depthwise else BaseConv


class Bottleneck(nn.Module):
    def __init__(self, cin: int, cout: int, shortcut: bool, depthwise: bool = False) -> None:
        super().__init__()
        self.conv1 = BaseConv(cin, cout, 1)
        self.conv2 = make_conv(depthwise)(cout, cout, 3)
        self.use_add = shortcut and cin == cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv2(self.conv1(x))
        return y + x if self.use_add else y


class CSPLayer(nn.Module):
    """CSP bottleneck with 3 convs (YOLOv5 C3), expansion 0.5."""

    def __init__(self, cin: int, cout: int, n: int, shortcut: bool = False, depthwise: bool = False) -> None:
        super().__init__()
        hidden = int(cout * 0.5)
        self.conv1 = BaseConv(cin, hidden, 1)
        self.conv2 = BaseConv(cin, hidden, 1)
        self.conv3 = BaseConv(2 * hidden, cout, 1)
        self.m = nn.Sequential(*[Bottleneck(hidden, hidden, shortcut, depthwise) for _ in range(n)])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv3(torch.cat((self.m(self.conv1(x)), self.conv2(x)), dim=1))


def _up2(x: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, scale_factor=2, mode="nearest-exact")


class PAFPN(nn.Module):
    """Top-down then bottom-up path aggregation over three maps (finest first, strides s, 2s, 4s; YOLOX's
    C3, C4, C5) → three levels (P3, P4, P5) of the same channels and strides."""

    def __init__(self, in_channels: tuple[int, int, int], depth: float, depthwise: bool = False) -> None:
        super().__init__()
        c0, c1, c2 = in_channels
        n = round(3 * depth)
        conv = make_conv(depthwise)
        self.in_channels = tuple(in_channels)
        self.lateral_conv0 = BaseConv(c2, c1, 1)
        self.C3_p4 = CSPLayer(2 * c1, c1, n, False, depthwise)
        self.reduce_conv1 = BaseConv(c1, c0, 1)
        self.C3_p3 = CSPLayer(2 * c0, c0, n, False, depthwise)
        self.bu_conv2 = conv(c0, c0, 3, 2)
        self.C3_n3 = CSPLayer(2 * c0, c1, n, False, depthwise)
        self.bu_conv1 = conv(c1, c1, 3, 2)
        self.C3_n4 = CSPLayer(2 * c1, c2, n, False, depthwise)

    def forward(self, feats: list[torch.Tensor] | tuple[torch.Tensor, ...]) -> list[torch.Tensor]:
        x2, x1, x0 = feats
        fpn_out0 = self.lateral_conv0(x0)
        f_out0 = self.C3_p4(torch.cat((_up2(fpn_out0), x1), dim=1))
        fpn_out1 = self.reduce_conv1(f_out0)
        pan_out2 = self.C3_p3(torch.cat((_up2(fpn_out1), x2), dim=1))
        pan_out1 = self.C3_n3(torch.cat((self.bu_conv2(pan_out2), fpn_out1), dim=1))
        pan_out0 = self.C3_n4(torch.cat((self.bu_conv1(pan_out1), fpn_out0), dim=1))
        return [pan_out2, pan_out1, pan_out0]
