"""The identity decoder: the predicted state is the predicted feature (the learning ladder's first rung)."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from registry import DECODERS, ConfigError, Dims


@dataclasses.dataclass
class IdentityDecoderConfig:
    pass


@DECODERS.register("identity", config=IdentityDecoderConfig)
class IdentityDecoder(nn.Module):
    """No decoder: f_hat = s_hat, so L_rec is the FDM's error on Δf itself (needs dims.state == dims.feat)."""

    def __init__(self, cfg: IdentityDecoderConfig, dims: Dims):
        super().__init__()
        if dims.state != dims.feat:
            raise ConfigError(f"decoder=identity reads states as features, but dims.state={dims.state} != "
                              f"dims.feat={dims.feat}: set dims.state={dims.feat} or use "
                              f"decoder=initial_frame_fusion")

    def forward(self, s_hat: torch.Tensor, f_first: torch.Tensor) -> torch.Tensor:
        return s_hat
