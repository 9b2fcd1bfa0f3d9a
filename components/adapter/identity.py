"""The identity adapter: the encoder's features are the states (the learning ladder's first rung)."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from registry import ADAPTERS, ConfigError, Dims


@dataclasses.dataclass
class IdentityAdapterConfig:
    pass


@ADAPTERS.register("identity", config=IdentityAdapterConfig)
class IdentityAdapter(nn.Module):
    """No adapter: s = f, so nothing can collapse the states (needs dims.state == dims.feat)."""

    def __init__(self, cfg: IdentityAdapterConfig, dims: Dims):
        super().__init__()
        if dims.state != dims.feat:
            raise ConfigError(f"adapter=identity keeps the features as states, but dims.state={dims.state} != "
                              f"dims.feat={dims.feat}: set dims.state={dims.feat} or use adapter=mlp")

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return f
