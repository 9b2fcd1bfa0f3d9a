"""The identity bottleneck."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from registry import BOTTLENECKS, Dims


@dataclasses.dataclass
class NoBottleneckConfig:
    pass


@BOTTLENECKS.register("none", config=NoBottleneckConfig)
class NoBottleneck(nn.Module):
    """No bottleneck: the IDM's continuous latent is used as is (ACT-LAM)."""

    def __init__(self, cfg: NoBottleneckConfig, dims: Dims):
        super().__init__()

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return z, z.new_zeros(())
