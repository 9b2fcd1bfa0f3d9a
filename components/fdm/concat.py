"""Concat-FDM (paper Tab. 13): patch and action embeddings concatenated and jointly projected."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from components.fdm.backbone import BackboneConfig, Block, FDMBackbone, per_frame
from components.layers import FeedForward
from registry import FDMS, Dims


@dataclasses.dataclass
class ConcatFDMConfig(BackboneConfig):
    """Backbone sizes only; the joint projection is each block's spatial FFN widened to read [patch | action]."""


class ConcatBlock(Block):
    def __init__(self, cfg: ConcatFDMConfig, dims: Dims):
        super().__init__(cfg)
        d = cfg.hidden
        self.action = nn.Linear(dims.latent, d)  # this block's action embedding
        # the spatial FFN reads [LN(x) | a] (2C) and keeps its usual ffn_mult * C hidden width
        self.s_ffn = FeedForward(2 * d, cfg.ffn_mult / 2, dim_out=d)

    def spatial(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        x = x + per_frame(self.s_attn, self.s_norm(x))
        a = self.action(z).unsqueeze(2).expand_as(x)
        return x + self.s_ffn(torch.cat([self.s_ffn_norm(x), a], dim=-1))


@FDMS.register("concat", config=ConcatFDMConfig)
class ConcatFDM(FDMBackbone):
    """Concat-FDM: each block jointly projects the concatenation of every patch token with z_t's embedding."""

    def __init__(self, cfg: ConcatFDMConfig, dims: Dims):
        super().__init__(cfg, dims)

    def make_block(self, cfg: ConcatFDMConfig, dims: Dims) -> Block:
        return ConcatBlock(cfg, dims)

    def condition(self, z: torch.Tensor) -> torch.Tensor:
        return z
