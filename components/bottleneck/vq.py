"""Vector-quantised latent actions (LAPO / Genie style)."""
from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F
from torch import nn

from registry import BOTTLENECKS, Dims


@dataclasses.dataclass
class VQBottleneckConfig:
    codes: int = 64  # codebook size
    beta: float = 0.25  # commitment weight (VQ-VAE's default)


@BOTTLENECKS.register("vq", config=VQBottleneckConfig)
class VQBottleneck(nn.Module):
    """Vector quantisation of z onto a learned codebook, straight-through gradients and a commitment loss."""

    def __init__(self, cfg: VQBottleneckConfig, dims: Dims):
        super().__init__()
        self.beta = cfg.beta
        self.codebook = nn.Embedding(cfg.codes, dims.latent)
        nn.init.uniform_(self.codebook.weight, -1.0 / cfg.codes, 1.0 / cfg.codes)

    def quantize(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Nearest code (B,T',dz) and its index (B,T')."""
        flat = z.reshape(-1, z.shape[-1])
        index = torch.cdist(flat, self.codebook.weight).argmin(dim=-1).view(z.shape[:-1])
        return self.codebook(index), index

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        q, _ = self.quantize(z)
        # the codebook term moves codes to the encodings, the commitment term keeps encodings near their code
        aux = F.mse_loss(q, z.detach()) + self.beta * F.mse_loss(z, q.detach())
        return z + (q - z).detach(), aux  # straight-through: forward uses q, gradients flow to z
