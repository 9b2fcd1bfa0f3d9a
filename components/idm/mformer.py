"""CoMo's Motion Q-Former IDM, in Moto's M-Former layout."""
from __future__ import annotations

import dataclasses
import enum

import torch
from torch import nn

from components.layers import TransformerBlock, learned
from registry import IDMS, Dims


class MFormerInput(str, enum.Enum):
    pair = "pair"  # [s_t | SEP | s_{t+1}] (Moto)
    difference = "difference"  # [s_t | SEP | s_{t+1} - s_t] (CoMo)


@dataclasses.dataclass
class MFormerIDMConfig:
    """One global transformer over [queries | s_t | SEP | s_{t+1}] per transition.

    Paper-scale defaults (interpretation): width 384 and 8 heads x 48 as the other ACT-LAM modules, depth 5 with
    FFN x3 gives ~8.3M params, inside the 8-9M that the mformer preset's 39.9M total leaves for its IDM.
    """

    input: MFormerInput = MFormerInput.pair
    hidden: int = 384
    depth: int = 5
    heads: int = 8
    head_dim: int = 48
    ffn_mult: float = 3.0
    queries: int = 8  # M learned motion queries


@IDMS.register("mformer", config=MFormerIDMConfig)
class MFormerIDM(nn.Module):
    """M-Former IDM (CoMo/Moto): learned queries in one global self-attention over both frames' state tokens."""

    def __init__(self, cfg: MFormerIDMConfig, dims: Dims):
        super().__init__()
        self.difference = MFormerInput(cfg.input) is MFormerInput.difference
        self.proj = nn.Linear(dims.state, cfg.hidden)
        self.queries = learned(cfg.queries, cfg.hidden)
        self.sep = learned(1, cfg.hidden)
        self.pos = learned(dims.patches, cfg.hidden)  # shared by both frames
        self.frame = learned(2, 1, cfg.hidden)  # which of the two frames a token is from
        self.blocks = nn.ModuleList(TransformerBlock(cfg.hidden, cfg.heads, cfg.head_dim, cfg.ffn_mult) for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(cfg.hidden)
        self.out = nn.Linear(cfg.queries * cfg.hidden, dims.latent)  # concatenated queries keep their identities

    def forward(self, s_prev: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        B, T, _, _ = s_prev.shape
        second = s_next - s_prev if self.difference else s_next
        frames = self.proj(torch.stack([s_prev, second], dim=2)) + self.pos + self.frame  # (B,T',2,P,C)
        frames = frames.flatten(0, 1)  # transitions are independent: fold T' into the batch
        n = frames.shape[0]
        M = self.queries.shape[0]
        x = torch.cat([self.queries.expand(n, -1, -1), frames[:, 0], self.sep.expand(n, -1, -1), frames[:, 1]], dim=1)
        for block in self.blocks:
            x = block(x)  # (2P+1+M)^2 attention per transition
        q = self.norm(x[:, :M])  # read out the query states only
        return self.out(q.flatten(1)).unflatten(0, (B, T))
