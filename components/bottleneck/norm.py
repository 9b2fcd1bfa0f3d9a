"""Per-dimension standardisation of the latent action over the batch (a normaliser, not a capacity limit)."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from components.layers import TokenBatchNorm
from registry import BOTTLENECKS, Dims


@dataclasses.dataclass
class NormBottleneckConfig:
    momentum: float = 0.1  # running statistics used in eval


@BOTTLENECKS.register("norm", config=NormBottleneckConfig)
class NormBottleneck(nn.Module):
    """Standardised z: BatchNorm without affine over every transition of the batch (running stats in eval).

    An IDM whose output barely varies across samples at init (AQ-IDM: std 0.007) feeds the FDM a near-constant z
    that it learns to ignore, and z collapses further; unit variance per dimension keeps z visible from step 0
    (docs/learning.md)."""

    def __init__(self, cfg: NormBottleneckConfig, dims: Dims):
        super().__init__()
        self.norm = TokenBatchNorm(dims.latent, cfg.momentum)

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.norm(z), z.new_zeros(())
