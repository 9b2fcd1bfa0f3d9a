"""The shared FDM backbone (paper Tab. 7); the registered FDMs differ only in how they inject the action.

    s (B,T',P,ds) -> in-projection + learned spatial (grid x grid) and temporal (max_frames) positions
      -> depth x Block: a spatial layer (attention within each frame, FFN) then a temporal layer (causal attention
         across frames per patch, FFN)
      -> LayerNorm -> out-projection -> ds_hat (B,T',P,ds), the residual of Eq. 2

Only the temporal attention mixes frames, and it is causal, so the prediction for frame t sees states and actions
up to t: teacher forcing and autoregressive rollout see the same context *(interpretation)*. Everything else (the
conditioning, the norms, the spatial layers) acts within one frame, so `step` predicts one frame at a time from a
`StepCache` of each block's temporal keys and values: an h-step rollout costs h frames, not h(h+1)/2.

A variant subclasses `FDMBackbone` and overrides `make_block` (return a `Block` subclass) and `condition` (z ->
whatever its blocks read). Each block maps `(x, c, kv) -> (x, c)`, so a variant whose conditioning evolves (AT-FDM's
action token) returns the updated `c`; the others return it unchanged. `kv` is the block's cache in `step` (None in
`forward`); a block passes it to `time_attention`, its only cross-frame operation.

Every FDM (these and the per-frame `conv.py`) has the step API `step(s_t, z_t, cache) -> (ds_hat_t, cache)`, which
`LAM.rollout` uses.
"""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from components.layers import Attention, FeedForward, KVCache, learned
from registry import Dims


@dataclasses.dataclass
class BackboneConfig:
    """Backbone sizes; the defaults are the paper scale (Tab. 7). Variant configs extend this."""

    hidden: int = 384
    depth: int = 4
    heads: int = 8
    head_dim: int = 48
    ffn_mult: float = 4.0
    max_frames: int = 64  # length of the learned temporal position table
    zero_out: bool = True  # zero-init the output projection: ds_hat starts at 0, the copy baseline *(interpretation:
                           # the paper is silent; docs/learning.md)*


def per_frame(fn, x: torch.Tensor, **kw) -> torch.Tensor:
    """Token op within each frame: x (B,T,N,C), folded to (B*T,N,C) so SDPA sees plain 4D inputs."""
    B, T = x.shape[:2]
    kw = {k: (v.flatten(0, 1) if torch.is_tensor(v) else v) for k, v in kw.items()}  # per-frame context
    return fn(x.flatten(0, 1), **kw).unflatten(0, (B, T))


def per_patch(fn, x: torch.Tensor, **kw) -> torch.Tensor:
    """Token op across frames for each patch: x (B,T,P,C) -> the op sees (B*P,T,C)."""
    B, T, P, C = x.shape
    y = fn(x.transpose(1, 2).reshape(B * P, T, C), **kw)
    return y.reshape(B, P, T, -1).transpose(1, 2)


class Block(nn.Module):
    """One factorised block: a pre-norm spatial layer (attention within a frame, FFN), then a causal temporal one.

    Variants override `spatial` and/or `temporal` (or `forward`) and reuse these modules.
    """

    def __init__(self, cfg: BackboneConfig):
        super().__init__()
        d = cfg.hidden
        self.s_norm, self.s_attn = nn.LayerNorm(d), Attention(d, cfg.heads, cfg.head_dim)
        self.s_ffn_norm, self.s_ffn = nn.LayerNorm(d), FeedForward(d, cfg.ffn_mult)
        self.t_norm, self.t_attn = nn.LayerNorm(d), Attention(d, cfg.heads, cfg.head_dim)
        self.t_ffn_norm, self.t_ffn = nn.LayerNorm(d), FeedForward(d, cfg.ffn_mult)

    def forward(self, x: torch.Tensor, c, kv: KVCache | None = None):
        return self.temporal(self.spatial(x, c), c, kv), c

    def spatial(self, x: torch.Tensor, c) -> torch.Tensor:
        x = x + per_frame(self.s_attn, self.s_norm(x))
        return x + self.s_ffn(self.s_ffn_norm(x))

    def temporal(self, x: torch.Tensor, c, kv: KVCache | None = None) -> torch.Tensor:
        x = x + self.time_attention(self.t_norm(x), kv)
        return x + self.t_ffn(self.t_ffn_norm(x))

    def time_attention(self, h: torch.Tensor, kv: KVCache | None = None) -> torch.Tensor:
        """Causal attention across frames, per patch, on h (B,T,P,C). With the block's cache `kv` (in `step`), h is
        the newest frame(s), which attend to the cached earlier frames too, and join the cache."""
        if kv is None:
            return per_patch(self.t_attn, h, causal=True)
        return per_patch(self.t_attn.forward_cached, h, cache=kv)


@dataclasses.dataclass
class StepCache:
    """What `FDMBackbone.step` keeps between frames: the next frame's index t (its temporal position) and, per block,
    the temporal attention's keys and values of frames < t."""

    t: int
    layers: list[KVCache]


class FDMBackbone(nn.Module):
    """Shared factorised spatial/causal-temporal FDM backbone; subclasses add the action conditioning."""

    def __init__(self, cfg: BackboneConfig, dims: Dims):
        super().__init__()
        d = cfg.hidden
        self.dims, self.max_frames = dims, cfg.max_frames
        self.inp = nn.Linear(dims.state, d)
        self.pos_space = learned(dims.patches, d)
        self.pos_time = learned(cfg.max_frames, d)
        self.blocks = nn.ModuleList(self.make_block(cfg, dims) for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(d)
        self.out = nn.Linear(d, dims.state)
        if cfg.zero_out:  # a random head predicts residuals ~10x the true Δs, which takes ~100 steps to unlearn
            nn.init.zeros_(self.out.weight)
            nn.init.zeros_(self.out.bias)

    def make_block(self, cfg: BackboneConfig, dims: Dims) -> Block:
        return Block(cfg)

    def condition(self, z: torch.Tensor):
        """z (B,T',dz) -> what the blocks read as `c`."""
        raise NotImplementedError

    def embed(self, s: torch.Tensor, start: int = 0) -> torch.Tensor:
        """States (B,T,P,ds) of frames start .. start+T-1 -> tokens with their spatial and temporal positions."""
        T, P = s.shape[1], s.shape[2]
        if P != self.dims.patches or s.shape[-1] != self.dims.state:
            raise ValueError(f"fdm: states {tuple(s.shape)} do not match (B,T',{self.dims.patches},{self.dims.state})")
        if start + T > self.max_frames:
            raise ValueError(f"fdm: {start + T} transitions exceed the temporal position table ({self.max_frames}); "
                             f"raise fdm.max_frames")
        return self.inp(s) + self.pos_space + self.pos_time[start:start + T, None]

    def forward(self, s: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Teacher forcing: states s (B,T',P,ds) and actions z (B,T',dz) -> ds_hat (B,T',P,ds), causal in time."""
        return self._predict(s, z)

    def step(self, s: torch.Tensor, z: torch.Tensor, cache: StepCache | None = None
             ) -> tuple[torch.Tensor, StepCache]:
        """One frame of an autoregressive rollout: s (B,P,ds) and z (B,dz) of frame t -> ds_hat (B,P,ds), equal to
        `forward(s_{0..t}, z_{0..t})[:, t]`. `cache` holds frames 0..t-1 (None at t = 0); it is updated in place and
        returned for frame t+1."""
        if cache is None:
            cache = StepCache(0, [KVCache() for _ in self.blocks])
        ds_hat = self._predict(s[:, None], z[:, None], cache)[:, 0]
        cache.t += 1
        return ds_hat, cache

    def _predict(self, s: torch.Tensor, z: torch.Tensor, cache: StepCache | None = None) -> torch.Tensor:
        if z.shape[:2] != s.shape[:2]:
            raise ValueError(f"fdm: z {tuple(z.shape)} and states {tuple(s.shape)} disagree on (B,T')")
        x, c = self.embed(s, cache.t if cache else 0), self.condition(z)
        for i, block in enumerate(self.blocks):
            x, c = block(x, c, cache.layers[i] if cache else None)
        return self.out(self.norm(x))
