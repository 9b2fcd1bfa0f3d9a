"""Add-FDM (paper Tab. 13): a broadcast action embedding added to every patch token."""
from __future__ import annotations

import dataclasses

import torch

from components.fdm.backbone import BackboneConfig, Block, FDMBackbone
from components.layers import FeedForward
from registry import FDMS, Dims


@dataclasses.dataclass
class AddFDMConfig(BackboneConfig):
    """Backbone sizes plus the per-block action MLP's width (hidden = action_mult * dz).

    *(interpretation)* The paper matches every B.8 FDM to ~18M; a per-block MLP dz -> 4dz -> hidden gives Add-FDM
    ~17.2M at paper scale.
    """

    action_mult: float = 4.0


class AddBlock(Block):
    def __init__(self, cfg: AddFDMConfig, dims: Dims):
        super().__init__(cfg)
        self.action = FeedForward(dims.latent, cfg.action_mult, dim_out=cfg.hidden)

    def spatial(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        x = x + self.action(z).unsqueeze(2)  # (B,T',1,C): the same embedding on every patch of frame t
        return super().spatial(x, z)


@FDMS.register("add", config=AddFDMConfig)
class AddFDM(FDMBackbone):
    """Add-FDM: each block adds a broadcast embedding of z_t to every patch token (paper B.8)."""

    def __init__(self, cfg: AddFDMConfig, dims: Dims):
        super().__init__(cfg, dims)

    def make_block(self, cfg: AddFDMConfig, dims: Dims) -> Block:
        return AddBlock(cfg, dims)

    def condition(self, z: torch.Tensor) -> torch.Tensor:
        return z
