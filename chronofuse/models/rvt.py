"""RVT recurrent encoder (Gehrig & Scaramuzza, "Recurrent Vision Transformers for Object Detection with Event
Cameras", CVPR 2023), written from the paper and its public configuration.

Four stages with strides 4/8/16/32 px (the first `ModelConfig.num_stages` are built: 3 when the PAFPN reads stages
1–3). Each stage: overlapping strided conv (kernel 2·f−1, no bias) + LayerNorm
(channels-last) → `num_blocks` MaxViT blocks (window attention then grid attention, each with pre-norm MHSA and MLP,
both LayerScaled residuals) → a 1×1-conv LSTM (RVT's `DWSConvLSTM2d` with `dws_conv=False`) whose hidden state is
the stage output and the next stage's input. Tensors are NCHW between stages.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from chronofuse.models.config import ModelConfig

LstmState = tuple[torch.Tensor, torch.Tensor]


class ConvDownsample(nn.Module):
    """Strided conv (overlapping: kernel 2f−1, padding f−1) NCHW → LayerNorm, output NHWC."""

    def __init__(self, dim_in: int, dim_out: int, factor: int, overlap: bool = True) -> None:
        super().__init__()
        k, pad = ((factor - 1) * 2 + 1, factor - 1) if overlap else (factor, 0)
        self.conv = nn.Conv2d(dim_in, dim_out, kernel_size=k, stride=factor, padding=pad, bias=False)
        self.norm = nn.LayerNorm(dim_out, eps=1e-5)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(self.conv(x).permute(0, 2, 3, 1))


class SelfAttention(nn.Module):
    """Multi-head self-attention over the token axis of (N, T, C) (qkv and proj with bias, no position bias)."""

    def __init__(self, dim: int, dim_head: int) -> None:
        super().__init__()
        self.num_heads = dim // dim_head
        self.dim_head = dim_head
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, t, c = x.shape
        q, k, v = self.qkv(x).view(n, t, 3, self.num_heads, self.dim_head).permute(2, 0, 3, 1, 4).unbind(0)
        y = F.scaled_dot_product_attention(q, k, v)          # scale dim_head**-0.5, softmax over keys
        return self.proj(y.transpose(1, 2).reshape(n, t, c))


def window_partition(x: torch.Tensor, p: tuple[int, int]) -> torch.Tensor:
    """(B, H, W, C) → (B·H/ph·W/pw, ph·pw, C): non-overlapping local ph×pw windows."""
    b, h, w, c = x.shape
    x = x.view(b, h // p[0], p[0], w // p[1], p[1], c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(-1, p[0] * p[1], c)


def window_reverse(x: torch.Tensor, p: tuple[int, int], h: int, w: int) -> torch.Tensor:
    c = x.shape[-1]
    x = x.view(-1, h // p[0], w // p[1], p[0], p[1], c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(-1, h, w, c)


def grid_partition(x: torch.Tensor, g: tuple[int, int]) -> torch.Tensor:
    """(B, H, W, C) → (B·H/gh·W/gw, gh·gw, C): a gh×gw grid of tokens spaced H/gh, W/gw apart (global, dilated)."""
    b, h, w, c = x.shape
    x = x.view(b, g[0], h // g[0], g[1], w // g[1], c).permute(0, 2, 4, 1, 3, 5)
    return x.reshape(-1, g[0] * g[1], c)


def grid_reverse(x: torch.Tensor, g: tuple[int, int], h: int, w: int) -> torch.Tensor:
    c = x.shape[-1]
    x = x.view(-1, h // g[0], w // g[1], g[0], g[1], c).permute(0, 3, 1, 4, 2, 5)
    return x.reshape(-1, h, w, c)


class PartitionAttention(nn.Module):
    """x + LS(Attn(LN(x))) over window or grid partitions, then x + LS(MLP(LN(x))); NHWC in and out."""

    def __init__(self, dim: int, grid: bool, cfg: ModelConfig, skip_first_norm: bool) -> None:
        super().__init__()
        self.grid = grid
        self.norm1 = nn.Identity() if skip_first_norm else nn.LayerNorm(dim, eps=1e-5)
        self.attn = SelfAttention(dim, cfg.dim_head)
        self.ls1 = nn.Parameter(torch.full((dim,), cfg.ls_init_value))
        self.norm2 = nn.LayerNorm(dim, eps=1e-5)
        hidden = dim * cfg.mlp_ratio
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim))
        self.ls2 = nn.Parameter(torch.full((dim,), cfg.ls_init_value))

    def forward(self, x: torch.Tensor, p: tuple[int, int]) -> torch.Tensor:
        _, h, w, _ = x.shape
        if h % p[0] or w % p[1]:
            raise ValueError(f"feature map {h}x{w} not divisible by partition size {p[0]}x{p[1]}")
        y = self.norm1(x)
        if self.grid:
            y = grid_reverse(self.attn(grid_partition(y, p)), p, h, w)
        else:
            y = window_reverse(self.attn(window_partition(y, p)), p, h, w)
        x = x + self.ls1 * y
        return x + self.ls2 * self.mlp(self.norm2(x))


class ConvLSTM1x1(nn.Module):
    """RVT's `DWSConvLSTM2d` (dws_conv=False): gates = Conv1×1([x ‖ h]) → (forget, input, output, cell input).

    c' = σ(f)·c + σ(i)·tanh(g), h' = σ(o)·tanh(c'). A missing state means h = c = 0.
    """

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim
        self.conv1x1 = nn.Conv2d(2 * dim, 4 * dim, kernel_size=1)

    def forward(self, x: torch.Tensor, state: LstmState | None) -> LstmState:
        if state is None:
            h, c = torch.zeros_like(x), torch.zeros_like(x)
        else:
            h, c = state
        mix = self.conv1x1(torch.cat((x, h), dim=1))
        gates, cell_in = torch.tensor_split(mix, [3 * self.dim], dim=1)
        f, i, o = torch.sigmoid(gates).chunk(3, dim=1)
        c = f * c + i * torch.tanh(cell_in)
        return o * torch.tanh(c), c


class RVTStage(nn.Module):
    def __init__(self, dim_in: int, dim: int, factor: int, num_blocks: int, cfg: ModelConfig) -> None:
        super().__init__()
        self.downsample = ConvDownsample(dim_in, dim, factor, cfg.downsample_overlap)
        blocks = []
        for i in range(num_blocks):
            # the downsampling output is already normed: RVT skips the first block's first norm
            blocks.append(PartitionAttention(dim, grid=False, cfg=cfg, skip_first_norm=i == 0))
            blocks.append(PartitionAttention(dim, grid=True, cfg=cfg, skip_first_norm=False))
        self.blocks = nn.ModuleList(blocks)
        self.lstm = ConvLSTM1x1(dim)

    def forward(self, x: torch.Tensor, state: LstmState | None, p: tuple[int, int]) -> LstmState:
        x = self.downsample(x)
        for blk in self.blocks:
            x = blk(x, p)
        return self.lstm(x.permute(0, 3, 1, 2).contiguous(), state)


class RVTEncoder(nn.Module):
    """G: (B, C_in, H, W) with H, W multiples of `cfg.input_size_multiple` → `cfg.num_stages` stage maps (stage
    output = LSTM h; 4 by default) and the new per-stage LSTM states."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        dims = cfg.stage_dims
        dim_in = cfg.input_channels
        stages = []
        for i, (dim, nb) in enumerate(zip(dims[:cfg.num_stages], cfg.num_blocks)):
            stages.append(RVTStage(dim_in, dim, cfg.stem_patch_size if i == 0 else 2, nb, cfg))
            dim_in = dim
        self.stages = nn.ModuleList(stages)

    def partition_size(self, height: int, width: int) -> tuple[int, int]:
        """Window/grid partition size for a padded input of height×width px (see `ModelConfig`)."""
        if self.cfg.partition_size is not None:
            return tuple(self.cfg.partition_size)  # type: ignore[return-value]
        d = self.cfg.strides[3] * self.cfg.partition_split_32
        return height // d, width // d

    def forward(self, x: torch.Tensor, states: list[LstmState] | None = None
                ) -> tuple[list[torch.Tensor], list[LstmState]]:
        p = self.partition_size(x.shape[-2], x.shape[-1])
        feats: list[torch.Tensor] = []
        new_states: list[LstmState] = []
        for i, stage in enumerate(self.stages):
            h, c = stage(x, None if states is None else states[i], p)
            feats.append(h)
            new_states.append((h, c))
            x = h
        return feats, new_states
