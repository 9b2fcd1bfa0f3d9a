"""The minimal IDM: a per-patch linear map of [s_t, Δs_t], flattened over the grid, then an MLP."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from components.layers import TokenBatchNorm
from registry import IDMS, Dims


@dataclasses.dataclass
class MLPIDMConfig:
    """docs/design.md section 3's minimal LAM (probe R² 0.98 on the cpu-scale shapes features in 500 steps)."""

    patch_dim: int = 32  # per-patch code width before flattening
    hidden: int = 512
    depth: int = 2  # hidden layers of the MLP


@IDMS.register("mlp", config=MLPIDMConfig)
class MLPIDM(nn.Module):
    """Minimal IDM: standardised [s_t, Δs] per patch -> linear -> flattened (keeps where things moved) -> MLP."""

    def __init__(self, cfg: MLPIDMConfig, dims: Dims):
        super().__init__()
        # Per-channel standardisation from batch statistics (running ones at eval): Δs is ~0 on static patches and
        # far smaller than s, so without it the motion is a rounding error of the input.
        self.norm = TokenBatchNorm(2 * dims.state)
        self.patch = nn.Linear(2 * dims.state, cfg.patch_dim)
        layers, width = [], dims.patches * cfg.patch_dim
        for _ in range(cfg.depth):
            layers += [nn.Linear(width, cfg.hidden), nn.SiLU()]
            width = cfg.hidden
        self.mlp = nn.Sequential(*layers, nn.Linear(width, dims.latent))

    def forward(self, s_prev: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        x = torch.cat([s_prev, s_next - s_prev], dim=-1)  # (B,T',P,2ds)
        x = self.norm(x)
        return self.mlp(self.patch(x).flatten(2))
