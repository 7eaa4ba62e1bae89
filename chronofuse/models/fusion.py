"""Cross-Time Fusion Module (ChronoFuse).

Per pyramid level ℓ with C_ℓ channels: P_ℓ(U) = SiLU(BN_ℓ(Conv1×1_ℓ(U))) with C_ℓ/2 outputs (conv without bias),
shared between the past and present inputs and independent across levels; R^ℓ = [P_ℓ(H^ℓ) ‖ P_ℓ(F^ℓ)] (past then
present, channel concat, C_ℓ channels); F̃^ℓ = F^ℓ + R^ℓ (`residual=True`) or F̃^ℓ = R^ℓ. BN γ = β = 0 at init,
so P_ℓ ≡ 0 and the residual module starts as the identity. Parameters per level: C_ℓ²/2 + C_ℓ.
"""

from __future__ import annotations

import torch
from torch import nn


class LevelProjection(nn.Module):
    """P_ℓ: Conv1×1 (no bias) C → C/2 → BatchNorm (γ = β = 0 at init) → SiLU."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        if channels % 2:
            raise ValueError(f"fusion needs an even channel count, got {channels}")
        self.conv = nn.Conv2d(channels, channels // 2, kernel_size=1, bias=False)
        self.bn = nn.BatchNorm2d(channels // 2)
        nn.init.zeros_(self.bn.weight)
        nn.init.zeros_(self.bn.bias)
        self.act = nn.SiLU()

    def forward(self, u: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(u)))


class CrossTimeFusion(nn.Module):
    def __init__(self, channels: tuple[int, ...], residual: bool = True) -> None:
        super().__init__()
        self.residual = residual
        self.proj = nn.ModuleList([LevelProjection(c) for c in channels])

    def forward(self, past: list[torch.Tensor], present: list[torch.Tensor]) -> list[torch.Tensor]:
        out = []
        for p, h, f in zip(self.proj, past, present):
            # one BN pass over both inputs (same P_ℓ; in training mode BN statistics are over past and present)
            b = f.shape[0]
            ph, pf = p(torch.cat((h, f), dim=0)).split(b, dim=0)
            r = torch.cat((ph, pf), dim=1)
            out.append(f + r if self.residual else r)
        return out
