"""Cross-Time Fusion Module (ChronoFuse).

Per pyramid level ℓ with C_ℓ channels: P_ℓ(U) = SiLU(BN_ℓ(Conv1×1_ℓ(U))) with C_ℓ/2 outputs (conv without bias),
shared between the past and present inputs and independent across levels; R^ℓ = [P_ℓ(H^ℓ) ‖ P_ℓ(F^ℓ)] (past then
present, channel concat, C_ℓ channels); F̃^ℓ = F^ℓ + R^ℓ (`residual=True`) or F̃^ℓ = R^ℓ.

Initialisations (`FUSION_INITS`), both the identity at init for the residual module:
- ``paper``: BN γ = β = 0, so P_ℓ ≡ 0. The 1×1 convolution gets no gradient until γ grows, and β (a constant
  offset) learns first.
- ``gate``: P_ℓ at PyTorch's default init (a unit-scale projection of H and F from the first step) and a learnable
  scalar gate per level, F̃^ℓ = F^ℓ + α_ℓ R^ℓ with α_ℓ = 0 at init (ReZero-style); the gate's gradient is the
  correlation of R with the loss gradient, and the projection trains once α_ℓ ≠ 0. Residual module only.

Parameters per level: C_ℓ²/2 + C_ℓ (+ 1 with the gate).
"""

from __future__ import annotations

import torch
from torch import nn

#: fusion initialisations (see the module docstring)
FUSION_INITS = ("paper", "gate")


class LevelProjection(nn.Module):
    """P_ℓ: Conv1×1 (no bias) C → C/2 → BatchNorm → SiLU; `zero_bn`: BN γ = β = 0 at init (P_ℓ ≡ 0)."""

    def __init__(self, channels: int, zero_bn: bool = True) -> None:
        super().__init__()
        if channels % 2:
            raise ValueError(f"fusion needs an even channel count, got {channels}")
        self.conv = nn.Conv2d(channels, channels // 2, kernel_size=1, bias=False)
        self.bn = nn.BatchNorm2d(channels // 2)
        if zero_bn:
            nn.init.zeros_(self.bn.weight)
            nn.init.zeros_(self.bn.bias)
        self.act = nn.SiLU()

    def forward(self, u: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(u)))


class CrossTimeFusion(nn.Module):
    """The module of the docstring above over the levels' `channels` (one per pyramid level, finest first:
    `Detector.level_channels`, at strides 8/16/32 px by default, 4/8/16 px with `fpn_in_stages` (1, 2, 3))."""

    def __init__(self, channels: tuple[int, ...], residual: bool = True, init: str = "paper") -> None:
        super().__init__()
        if init not in FUSION_INITS:
            raise ValueError(f"unknown fusion init {init!r}; choose from {', '.join(FUSION_INITS)}")
        if init == "gate" and not residual:
            raise ValueError("fusion init 'gate' needs the residual module (F~ = F + a R)")
        self.residual = residual
        self.init = init
        self.proj = nn.ModuleList([LevelProjection(c, zero_bn=init == "paper") for c in channels])
        self.gate = nn.Parameter(torch.zeros(len(channels))) if init == "gate" else None

    def forward(self, past: list[torch.Tensor], present: list[torch.Tensor]) -> list[torch.Tensor]:
        out = []
        for i, (p, h, f) in enumerate(zip(self.proj, past, present)):
            # one BN pass over both inputs (same P_ℓ; in training mode BN statistics are over past and present)
            b = f.shape[0]
            ph, pf = p(torch.cat((h, f), dim=0)).split(b, dim=0)
            r = torch.cat((ph, pf), dim=1)
            if self.gate is not None:
                r = self.gate[i] * r
            out.append(f + r if self.residual else r)
        return out
