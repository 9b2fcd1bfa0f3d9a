"""DiLA's ST-Transformer feature processor."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from components.layers import Attention, FeedForward, learned
from registry import PROCESSORS, Dims


@dataclasses.dataclass
class STTConfig:
    """Sizes at paper scale (DiLA code: 4 spatial then 4 causal temporal layers at width D, 8 heads x 64, GEGLU).

    *(interpretation)* The GEGLU hidden width is 8/3 D (2048 at D=768), so a gated FFN costs what a plain x4 one
    would; the stack is then ~50.4M, the paper's "Proc. 51M".
    """

    spatial_layers: int = 4
    temporal_layers: int = 4
    heads: int = 8
    head_dim: int = 64
    ffn_mult: float = 2.6667
    max_frames: int = 64  # length of the learned temporal position table


class Layer(nn.Module):
    """Pre-norm attention + GEGLU FFN over the second-to-last axis of (N, L, D)."""

    def __init__(self, dim: int, cfg: STTConfig, causal: bool):
        super().__init__()
        self.causal = causal
        self.norm1, self.attn = nn.LayerNorm(dim), Attention(dim, cfg.heads, cfg.head_dim)
        self.norm2, self.ffn = nn.LayerNorm(dim), FeedForward(dim, cfg.ffn_mult, geglu=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), causal=self.causal)
        return x + self.ffn(self.norm2(x))


@PROCESSORS.register("stt", config=STTConfig)
class STTransformer(nn.Module):
    """ST-Transformer (DiLA): spatial layers within each frame, then causal temporal layers across frames."""

    def __init__(self, cfg: STTConfig, dims: Dims):
        super().__init__()
        D, self.grid, self.max_frames = dims.feat, dims.grid, cfg.max_frames
        # position generator: a depthwise 3x3 conv over each frame's patch grid (spatial only, so time stays causal)
        self.peg = nn.Conv2d(D, D, 3, padding=1, groups=D)
        self.pos_time = learned(cfg.max_frames, D)  # added before the temporal layers
        self.spatial = nn.ModuleList(Layer(D, cfg, causal=False) for _ in range(cfg.spatial_layers))
        self.temporal = nn.ModuleList(Layer(D, cfg, causal=True) for _ in range(cfg.temporal_layers))
        self.norm = nn.LayerNorm(D)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        B, T, P, D = f.shape
        if P != self.grid * self.grid:
            raise ValueError(f"processor: {P} patches, expected grid {self.grid}x{self.grid}")
        if T > self.max_frames:
            raise ValueError(f"processor: {T} frames exceed the temporal position table ({self.max_frames}); "
                             f"raise processor.max_frames")
        x = f.reshape(B * T, P, D)
        grid = x.transpose(1, 2).reshape(B * T, D, self.grid, self.grid)
        x = x + self.peg(grid).flatten(2).transpose(1, 2)
        for layer in self.spatial:
            x = layer(x)  # (B*T, P, D): within each frame
        x = x.reshape(B, T, P, D).transpose(1, 2) + self.pos_time[:T]  # (B, P, T, D)
        x = x.reshape(B * P, T, D)
        for layer in self.temporal:
            x = layer(x)  # (B*P, T, D): causal across frames per patch
        x = x.reshape(B, P, T, D).transpose(1, 2)
        return self.norm(x)
