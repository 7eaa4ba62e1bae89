"""Optimizer and schedule (RVT's recipe): AdamW + OneCycle with linear annealing and no momentum cycling."""

from __future__ import annotations

import torch

from chronofuse.train.config import TrainConfig


def build_optimizer(model: torch.nn.Module, cfg: TrainConfig, lr: float) -> torch.optim.AdamW:
    return torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=cfg.weight_decay)


def build_scheduler(optimizer: torch.optim.Optimizer, cfg: TrainConfig, lr: float
                    ) -> torch.optim.lr_scheduler.OneCycleLR:
    """OneCycle over `cfg.steps`: from lr/div_factor up to lr (first pct_start of the steps), then linearly down to
    lr/final_div_factor at the last step (RVT's meaning of final_div_factor; PyTorch's is relative to the initial lr)."""
    return torch.optim.lr_scheduler.OneCycleLR(
        optimizer, max_lr=lr, total_steps=cfg.steps, pct_start=cfg.pct_start, div_factor=cfg.div_factor,
        final_div_factor=cfg.final_div_factor / cfg.div_factor, anneal_strategy="linear", cycle_momentum=False)
