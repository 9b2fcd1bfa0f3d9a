"""The state adapter."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from components.layers import ResidualMLP
from registry import ADAPTERS, Dims


@dataclasses.dataclass
class MLPAdapterConfig:
    hidden: int = 384
    depth: int = 3  # residual MLP blocks
    mult: float = 1.0  # block expansion; 1.0 gives the paper's ~1M adapter


@ADAPTERS.register("mlp", config=MLPAdapterConfig)
class MLPAdapter(nn.Module):
    """Per-patch residual MLP from features (D) to dynamics states (ds), paper Tab. 7."""

    def __init__(self, cfg: MLPAdapterConfig, dims: Dims):
        super().__init__()
        self.net = ResidualMLP(dims.feat, cfg.hidden, dims.state, cfg.depth, cfg.mult)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return self.net(f)
