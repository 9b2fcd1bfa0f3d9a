"""The identity processor."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from registry import PROCESSORS, Dims


@dataclasses.dataclass
class NoProcessorConfig:
    pass


@PROCESSORS.register("none", config=NoProcessorConfig)
class NoProcessor(nn.Module):
    """No feature processing: the adapter reads the encoder's features directly (ACT-LAM)."""

    def __init__(self, cfg: NoProcessorConfig, dims: Dims):
        super().__init__()

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return f
