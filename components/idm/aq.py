"""ACT-LAM's Action Query IDM (paper Sec. 3.2, Tab. 7)."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from components.layers import Attention, FeedForward, TokenBatchNorm, TransformerBlock, learned
from registry import IDMS, ConfigError, Dims


@dataclasses.dataclass
class AQIDMConfig:
    """Paper-scale defaults from Tab. 7 (~11.8M params).

    The transition encoder's "local 3D conv block" is read as depthwise 3x3x3 conv + pointwise MLP (ConvNeXt-like):
    a dense 3x3x3 conv at width 384 alone is 4M params a block, 12M for three, the paper's whole IDM budget.
    """

    hidden: int = 384  # d_e = d_q
    heads: int = 8
    head_dim: int = 48
    queries: int = 8  # M learned action queries
    conv_blocks: int = 3  # local 3D transition blocks
    kernel: int = 3  # conv kernel in (time, h, w)
    conv_mult: float = 4.0  # pointwise MLP expansion inside a conv block
    query_layers: int = 2  # query mixer: self-attention over the M queries of a step
    temporal_layers: int = 2  # temporal mixer: attention over time per query
    radius: int = 1  # temporal context radius: step t attends to t-radius..t+radius
    ffn_mult: float = 4.0  # mixer FFN expansion
    input_norm: str = "layer"  # Δs before the transition encoder: layer (per patch) | batch (per channel) | none


class ConvBlock(nn.Module):
    """Local 3D transition block on channels-last (B,T',h,w,C): depthwise 3D conv, LayerNorm, pointwise MLP."""

    def __init__(self, dim: int, kernel: int, mult: float):
        super().__init__()
        self.conv = nn.Conv3d(dim, dim, kernel, padding=kernel // 2, groups=dim)
        self.norm = nn.LayerNorm(dim)
        self.mlp = FeedForward(dim, mult)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.mlp(self.norm(self.depthwise(x)))

    def depthwise(self, x: torch.Tensor) -> torch.Tensor:
        """self.conv on channels-last (B,T,h,w,C), as a sum over the kernel's time taps of depthwise 2D convs on
        channels-last frames: the same numbers, 3.4x faster forward + backward on CPU than oneDNN's depthwise
        Conv3d, whose backward is ~25x its forward (BENCHMARKS.md)."""
        B, T, h, w, C = x.shape
        k = self.conv.kernel_size[0]
        padded = nn.functional.pad(x, (0, 0, 0, 0, 0, 0, k // 2, k // 2))  # zero steps before and after, in time
        weight = self.conv.weight.squeeze(1)  # (C,k,k,k): time tap, then the 2D kernel
        y = sum(nn.functional.conv2d(padded[:, dt:dt + T].reshape(B * T, h, w, C).permute(0, 3, 1, 2),
                                     weight[:, dt:dt + 1], self.conv.bias if dt == 0 else None,
                                     padding=k // 2, groups=C)
                for dt in range(k))
        return y.permute(0, 2, 3, 1).reshape(B, T, h, w, C)


@IDMS.register("aq", config=AQIDMConfig)
class AQIDM(nn.Module):
    """ACT-LAM's Action Query IDM: learned queries cross-attend to transition patches, gated into one z per step."""

    def __init__(self, cfg: AQIDMConfig, dims: Dims):
        super().__init__()
        self.grid, self.radius = dims.grid, cfg.radius
        # Normalise each patch's transition first: a small motion must not be drowned by the static patches'
        # constant tokens (without it, attention-only readout learned nothing in a supervised check at cpu scale).
        norms = {"layer": lambda: nn.LayerNorm(dims.state), "batch": lambda: TokenBatchNorm(dims.state),
                 "none": nn.Identity}
        if cfg.input_norm not in norms:
            raise ConfigError(f"idm.input_norm='{cfg.input_norm}': use {', '.join(norms)}")
        self.inp = nn.Sequential(norms[cfg.input_norm](), nn.Linear(dims.state, cfg.hidden))
        blocks = (ConvBlock(cfg.hidden, cfg.kernel, cfg.conv_mult) for _ in range(cfg.conv_blocks))
        self.encoder = nn.Sequential(*blocks)  # the transition encoder
        self.pos = learned(dims.patches, cfg.hidden)  # learned grid x grid position
        self.queries = learned(cfg.queries, cfg.hidden)
        self.xattn = Attention(cfg.hidden, cfg.heads, cfg.head_dim)
        block = lambda: TransformerBlock(cfg.hidden, cfg.heads, cfg.head_dim, cfg.ffn_mult)
        self.query_mixer = nn.ModuleList(block() for _ in range(cfg.query_layers))
        self.temporal_mixer = nn.ModuleList(block() for _ in range(cfg.temporal_layers))
        self.norm = nn.LayerNorm(cfg.hidden)
        self.gate = nn.Linear(cfg.hidden, 1)  # g: one importance logit per query
        self.f_query = nn.Linear(cfg.hidden, cfg.hidden)
        self.f_action = nn.Sequential(nn.Linear(cfg.hidden, cfg.hidden), nn.SiLU(), nn.Linear(cfg.hidden, dims.latent))

    def patches(self, s_prev: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        """Transition patch tokens E_t (B,T',P,C) from Δs_t = s_{t+1} - s_t."""
        x = self.inp(s_next - s_prev).unflatten(2, (self.grid, self.grid))  # (B,T',h,w,C), row-major P
        x = self.encoder(x).flatten(2, 3)  # convs see neighbouring patches and steps
        return x + self.pos

    def forward(self, s_prev: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        B, T = s_prev.shape[:2]
        e = self.patches(s_prev, s_next)
        q = self.queries.expand(B, T, -1, -1)
        h = q + self.xattn(q, context=e)  # action-to-patch only: M x P attention, patches never mix globally
        for block in self.query_mixer:
            h = block(h)  # (B,T',M,C): queries of one step exchange cues
        h = h.transpose(1, 2)  # (B,M,T',C): each query attends over time
        steps = torch.arange(T, device=h.device)
        near = (steps[:, None] - steps[None, :]).abs() <= self.radius  # band mask: t sees t-r..t+r
        for block in self.temporal_mixer:
            h = block(h, mask=near)
        h = self.norm(h.transpose(1, 2))  # H~_t (B,T',M,C)
        alpha = self.gate(h).softmax(dim=2)  # (B,T',M,1): softmax over queries
        return self.f_action((alpha * self.f_query(h)).sum(dim=2))  # z_t = f_action(alpha_t^T C_t)

    def attention(self, s_prev: torch.Tensor, s_next: torch.Tensor, per_head: bool = False) -> torch.Tensor:
        """Action-to-patch attention maps A_t (B,T',M,P), mean over heads ((B,T',heads,M,P) with per_head).

        The same projections as forward's fused SDPA call, written out so the softmax over patches is visible.
        """
        e = self.patches(s_prev, s_next)
        q, k, _ = self.xattn.project(self.queries, e)  # q (heads,M,d), k (B,T',heads,P,d)
        maps = (q @ k.transpose(-1, -2) * self.xattn.head_dim**-0.5).softmax(dim=-1)
        return maps if per_head else maps.mean(dim=2)
