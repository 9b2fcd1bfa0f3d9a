"""The initial-frame fusion decoder."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from components.layers import Attention, FeedForward, ResidualMLP, learned
from registry import DECODERS, Dims


@dataclasses.dataclass
class InitialFrameFusionConfig:
    hidden: int = 768  # structure and decoder hidden width
    structure_depth: int = 2  # residual MLP blocks of the structure decoder
    blocks: int = 2  # fusion blocks
    heads: int = 8
    head_dim: int = 96
    ffn_mult: float = 4.0


class FusionBlock(nn.Module):
    """Self-attention over a frame's patches, cross-attention to the first frame, FFN (all pre-norm)."""

    def __init__(self, dim: int, ref_dim: int, heads: int, head_dim: int, ffn_mult: float):
        super().__init__()
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.self_attn = Attention(dim, heads, head_dim)
        self.cross_attn = Attention(dim, heads, head_dim, context_dim=ref_dim)
        self.ffn = FeedForward(dim, ffn_mult)

    def forward(self, x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        x = x + self.self_attn(self.norm1(x))
        x = x + self.cross_attn(self.norm2(x), context=ref)
        return x + self.ffn(self.norm3(x))


@DECODERS.register("initial_frame_fusion", config=InitialFrameFusionConfig)
class InitialFrameFusionDecoder(nn.Module):
    """States back to encoder features, fused with the first frame's features as a visual anchor (Tab. 7)."""

    def __init__(self, cfg: InitialFrameFusionConfig, dims: Dims):
        super().__init__()
        self.structure = ResidualMLP(dims.state, cfg.hidden, cfg.hidden, cfg.structure_depth, mult=1.0)
        self.pos = learned(dims.patches, cfg.hidden)
        self.ref_norm = nn.LayerNorm(dims.feat)
        self.blocks = nn.ModuleList(
            FusionBlock(cfg.hidden, dims.feat, cfg.heads, cfg.head_dim, cfg.ffn_mult) for _ in range(cfg.blocks)
        )
        self.norm = nn.LayerNorm(cfg.hidden)
        self.out = nn.Linear(cfg.hidden, dims.feat)

    def forward(self, s_hat: torch.Tensor, f_first: torch.Tensor) -> torch.Tensor:
        x = self.structure(s_hat) + self.pos
        ref = self.ref_norm(f_first).unsqueeze(1)  # (B,1,P,D): one anchor shared by every predicted frame
        for block in self.blocks:
            x = block(x, ref)
        return self.out(self.norm(x))
