"""Gaussian latent actions with a KL prior (AdaWorld's beta-VAE style)."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from registry import BOTTLENECKS, Dims


@dataclasses.dataclass
class KLBottleneckConfig:
    beta: float = 1e-3  # KL weight (interpretation: small, so reconstruction still shapes z)


@BOTTLENECKS.register("kl", config=KLBottleneckConfig)
class KLBottleneck(nn.Module):
    """beta-VAE bottleneck: z -> (mean, logvar), a reparameterised sample in training, the mean in eval."""

    def __init__(self, cfg: KLBottleneckConfig, dims: Dims):
        super().__init__()
        self.beta = cfg.beta
        self.stats = nn.Linear(dims.latent, 2 * dims.latent)

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, logvar = self.stats(z).chunk(2, dim=-1)
        logvar = logvar.clamp(-30.0, 20.0)  # keeps exp() finite early in training
        # KL(N(mean, var) || N(0, 1)), summed over dz, averaged over transitions
        kl = 0.5 * (mean.pow(2) + logvar.exp() - 1.0 - logvar).sum(-1).mean()
        if self.training:
            z = mean + torch.randn_like(mean) * (0.5 * logvar).exp()
        else:
            z = mean
        return z, self.beta * kl
