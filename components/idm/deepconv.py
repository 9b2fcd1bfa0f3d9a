"""DiLA's DeepConv IDM."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from registry import IDMS, Dims


@dataclasses.dataclass
class DeepConvIDMConfig:
    """Channel schedule of the 3D conv pyramid. Defaults are DiLA's widths (~36M params at paper scale).

    Stage i runs at grid / 2**i (ceil) with min(channels * 2**i, max_channels) channels and `blocks[i]` residual
    blocks (0 past the end of the list); a strided conv halves the grid between stages until it is 1x1.
    `channels` is DiLA's 2 x its structure dim (32); at grid 16 the schedule is 64@16 128@8 256@4 512@2 512@1.
    """

    channels: int = 64  # stem width
    max_channels: int = 512
    blocks: list[int] = dataclasses.field(default_factory=lambda: [2, 2, 2, 1])  # residual blocks per stage
    groups: int = 8  # GroupNorm groups
    head_hidden: int = 1024
    dropout: float = 0.1


def conv3d(c_in: int, c_out: int, stride: int = 1) -> nn.Conv3d:
    # kernel 3 in (time, h, w); time stride 1 and padding 1 keep T', so z_t sees the neighbouring transitions
    return nn.Conv3d(c_in, c_out, 3, stride=(1, stride, stride), padding=1)


class ResBlock3d(nn.Module):
    """Pre-activation residual block: (GroupNorm, SiLU, Conv3d) x 2."""

    def __init__(self, dim: int, groups: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.GroupNorm(groups, dim), nn.SiLU(), conv3d(dim, dim),
            nn.GroupNorm(groups, dim), nn.SiLU(), conv3d(dim, dim),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.net(x)


@IDMS.register("deepconv", config=DeepConvIDMConfig)
class DeepConvIDM(nn.Module):
    """DiLA's DeepConv IDM: a 3D conv pyramid over state differences (B,ds,T',h,w), pooled to one z per step."""

    def __init__(self, cfg: DeepConvIDMConfig, dims: Dims):
        super().__init__()
        self.grid = dims.grid
        width = lambda i: min(cfg.channels * 2**i, cfg.max_channels)
        halvings = (dims.grid - 1).bit_length()  # stride-2 convs until the grid is 1x1 (ceil(log2 grid))
        layers = [conv3d(dims.state, width(0)), nn.GroupNorm(cfg.groups, width(0)), nn.SiLU()]
        for i in range(halvings + 1):
            layers += [ResBlock3d(width(i), cfg.groups) for _ in range(cfg.blocks[i] if i < len(cfg.blocks) else 0)]
            if i < halvings:
                c_in, c_out = width(i), width(i + 1)
                layers += [conv3d(c_in, c_out, stride=2), nn.GroupNorm(cfg.groups, c_out), nn.SiLU()]
        self.body = nn.Sequential(*layers)
        self.head = nn.Sequential(
            nn.Linear(width(halvings), cfg.head_hidden), nn.SiLU(), nn.Dropout(cfg.dropout),
            nn.Linear(cfg.head_hidden, dims.latent),
        )

    def forward(self, s_prev: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        B, T, _, C = s_prev.shape
        x = (s_next - s_prev).permute(0, 3, 1, 2).reshape(B, C, T, self.grid, self.grid)  # (B,ds,T',h,w), row-major P
        x = self.body(x)[..., 0, 0]  # (B,C',T'): the pyramid ends at 1x1
        return self.head(x.transpose(1, 2))
