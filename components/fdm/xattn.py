"""XAttn-FDM (paper Tab. 13): patch tokens attend to action embeddings as keys and values."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from components.fdm.backbone import BackboneConfig, Block, FDMBackbone, per_frame
from components.layers import Attention
from registry import FDMS, Dims


@dataclasses.dataclass
class XAttnFDMConfig(BackboneConfig):
    """Backbone sizes plus the number of action tokens z_t is projected into (the cross-attention's keys)."""

    tokens: int = 4


class XAttnBlock(Block):
    def __init__(self, cfg: XAttnFDMConfig, dims: Dims):
        super().__init__(cfg)
        self.x_norm, self.x_attn = nn.LayerNorm(cfg.hidden), Attention(cfg.hidden, cfg.heads, cfg.head_dim)

    def spatial(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        x = x + per_frame(self.s_attn, self.s_norm(x))
        x = x + per_frame(self.x_attn, self.x_norm(x), context=a)  # frame t's patches -> frame t's action tokens
        return x + self.s_ffn(self.s_ffn_norm(x))


@FDMS.register("xattn", config=XAttnFDMConfig)
class XAttnFDM(FDMBackbone):
    """XAttn-FDM: a cross-attention in each block from the patch tokens to action tokens projected from z_t."""

    def __init__(self, cfg: XAttnFDMConfig, dims: Dims):
        super().__init__(cfg, dims)
        self.n_tokens = cfg.tokens
        self.tokens = nn.Linear(dims.latent, cfg.tokens * cfg.hidden)
        self.token_norm = nn.LayerNorm(cfg.hidden)

    def make_block(self, cfg: XAttnFDMConfig, dims: Dims) -> Block:
        return XAttnBlock(cfg, dims)

    def condition(self, z: torch.Tensor) -> torch.Tensor:
        return self.token_norm(self.tokens(z).unflatten(-1, (self.n_tokens, -1)))  # (B,T',M,C)
