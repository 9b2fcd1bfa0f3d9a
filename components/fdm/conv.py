"""The minimal FDM: z broadcast to every patch, a few 3x3 convolutions over the grid, one step at a time."""
from __future__ import annotations

import dataclasses
import itertools

import torch
import torch.nn.functional as F
from torch import nn

from components.layers import learned
from registry import FDMS, Dims


@dataclasses.dataclass
class ConvFDMConfig:
    """docs/design.md section 3's minimal LAM: no temporal context, so z is the only source of the motion."""

    hidden: int = 128
    layers: int = 3  # 3x3 convolutions; the last predicts Δs


@FDMS.register("conv", config=ConvFDMConfig)
class ConvFDM(nn.Module):
    """Minimal FDM: [s_t, z_t, position] per patch -> 3x3 convs over the grid -> Δs (each step on its own)."""

    def __init__(self, cfg: ConvFDMConfig, dims: Dims):
        super().__init__()
        self.grid = dims.grid
        self.pos = learned(dims.state, dims.grid, dims.grid)
        widths = [dims.state + dims.latent] + [cfg.hidden] * (cfg.layers - 1) + [dims.state]
        self.convs = nn.ModuleList(nn.Conv2d(a, b, 3, padding=1) for a, b in itertools.pairwise(widths))

    def forward(self, s: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        B, T, P, C = s.shape
        x = s.transpose(2, 3).reshape(B * T, C, self.grid, self.grid) + self.pos  # row-major patches
        zmap = z.reshape(B * T, -1, 1, 1).expand(-1, -1, self.grid, self.grid)
        x = torch.cat([x, zmap], dim=1)
        for i, conv in enumerate(self.convs):
            x = conv(x) if i == len(self.convs) - 1 else F.silu(conv(x))
        return x.reshape(B, T, C, P).transpose(2, 3)

    def step(self, s: torch.Tensor, z: torch.Tensor, cache: None = None) -> tuple[torch.Tensor, None]:
        """One rollout frame, s (B,P,ds) and z (B,dz) -> ds_hat (B,P,ds): each frame is on its own, so no cache."""
        return self.forward(s[:, None], z[:, None])[:, 0], None
