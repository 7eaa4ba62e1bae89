"""Optimizer and schedule: AdamW (RVT's optimizer) + linear warmup and linear decay.

Schedule over `steps` optimizer steps (the lr used by step s = 0..steps−1, as a multiple of the peak lr):
warmup for w = max(1, round(pct_start · steps)) steps from 1/div_factor linearly up to 1 at s = w, then linearly
down to 1/final_div_factor at s = steps − 1. This is RVT's OneCycle (linear annealing, no momentum cycling, its
meaning of final_div_factor), written out so that any step count works: ``OneCycleLR`` divides by zero when
pct_start · steps < 2 (e.g. 200 steps at RVT's 0.005) and warms up for a single step at 400.

Parameter groups: the Cross-Time Fusion Module (`model.fusion`) can run at `fusion_lr_mult` × the lr of the rest
(its BN γ starts at 0, so at the fine-tuning lr its branch would barely open within a short budget).
"""

from __future__ import annotations

import torch

from chronofuse.runconfig import TrainConfig


def param_groups(model: torch.nn.Module, cfg: TrainConfig, lr: float) -> list[dict]:
    """[{params, lr}] with the fusion module's parameters (if any) at ``lr · cfg.fusion_lr_mult``."""
    core = model.module if hasattr(model, "module") else model
    fusion = getattr(core, "fusion", None)
    fusion_ids = {id(p) for p in fusion.parameters()} if fusion is not None else set()
    base = [p for p in core.parameters() if id(p) not in fusion_ids]
    groups = [{"params": base, "lr": lr, "name": "base"}]
    if fusion_ids:
        groups.append({"params": [p for p in fusion.parameters()], "lr": lr * cfg.fusion_lr_mult, "name": "fusion"})
    return groups


def build_optimizer(model: torch.nn.Module, cfg: TrainConfig, lr: float) -> torch.optim.AdamW:
    return torch.optim.AdamW(param_groups(model, cfg, lr), lr=lr, weight_decay=cfg.weight_decay)


def warmup_steps(cfg: TrainConfig) -> int:
    """Warmup length w (steps): max(1, round(pct_start · steps)), at most steps − 1 (≥ 1 step of decay if any)."""
    return max(1, min(int(round(cfg.pct_start * cfg.steps)), max(1, cfg.steps - 1)))


def lr_factor(step: int, cfg: TrainConfig) -> float:
    """Multiple of the peak lr used by optimizer step `step` (0-based); see the module docstring."""
    w = warmup_steps(cfg)
    lo, end = 1.0 / cfg.div_factor, 1.0 / cfg.final_div_factor
    if step < w:
        return lo + (1.0 - lo) * step / w
    last = cfg.steps - 1
    if last <= w:
        return 1.0
    return 1.0 + (end - 1.0) * min(step - w, last - w) / (last - w)


def build_scheduler(optimizer: torch.optim.Optimizer, cfg: TrainConfig, lr: float) -> torch.optim.lr_scheduler.LambdaLR:
    """Per-step schedule of `lr_factor` applied to every parameter group's own lr."""
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: lr_factor(s, cfg))
