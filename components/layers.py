"""Building blocks shared by components: attention through SDPA, feed-forwards, residual MLPs."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def learned(*shape: int) -> nn.Parameter:
    """A learned position, query or token embedding, drawn N(0, 0.02^2). The in-place scale rounds as `randn * 0.02`
    does, and on the meta device (a sweep's validation build) it has a C++ kernel where the out-of-place one runs a
    Python reference that imports torch._dynamo (~2 s of a dry run)."""
    return nn.Parameter(torch.randn(*shape).mul_(0.02))


class Attention(nn.Module):
    """Multi-head attention; self-attention when `context` is None, cross-attention otherwise."""

    def __init__(self, dim: int, heads: int, head_dim: int, context_dim: int | None = None):
        super().__init__()
        inner = heads * head_dim
        self.heads, self.head_dim = heads, head_dim
        self.q = nn.Linear(dim, inner, bias=False)
        self.kv = nn.Linear(context_dim or dim, 2 * inner, bias=False)
        self.out = nn.Linear(inner, dim)

    def project(self, x: torch.Tensor, context: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """q, k, v as (..., heads, N, head_dim); also used to read attention maps out explicitly."""
        q = self.q(x).unflatten(-1, (self.heads, self.head_dim)).transpose(-2, -3)
        k, v = self.kv(context).unflatten(-1, (2, self.heads, self.head_dim)).unbind(-3)
        return q, k.transpose(-2, -3), v.transpose(-2, -3)

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None, causal: bool = False,
                mask: torch.Tensor | None = None) -> torch.Tensor:
        """`mask` (N,N) bool, True = may attend."""
        q, k, v = self.project(x, x if context is None else context)
        lead = q.shape[:-3]
        # A context shared over the last leading dims (one first frame for all T) is projected once and those dims
        # join the query length: each query still attends to the same keys, in one call on unexpanded keys.
        shared = len(lead)
        while (mask is None and not causal and k.dim() == q.dim() and shared > 0 and k.shape[shared - 1] == 1
               and lead[shared - 1] != 1):
            shared -= 1
        if shared == len(lead):
            y = attend(q, k, v, mask, causal)
        else:
            q = q.movedim(-3, shared).flatten(shared + 1, -2)  # (*lead[:shared], heads, prod(lead[shared:]) * N, d)
            k, v = k.flatten(shared, -3), v.flatten(shared, -3)  # the shared size-1 dims merge into heads
            y = attend(q, k, v).unflatten(-2, (*lead[shared:], -1)).movedim(shared, -3)  # (*lead, heads, N, d)
        return self.out(y.transpose(-2, -3).flatten(-2))

    def forward_cached(self, x: torch.Tensor, cache: KVCache) -> torch.Tensor:
        """Causal self-attention of new tokens x (..., N, C) that follow the tokens in `cache`: each attends to the
        cached keys and values and to the new tokens up to itself. The new keys and values join the cache."""
        q, k, v = self.project(x, x)
        if cache.k is not None:
            k, v = torch.cat([cache.k, k], -2), torch.cat([cache.v, v], -2)
        cache.k, cache.v = k, v
        n, total = q.shape[-2], k.shape[-2]
        mask = None if n == 1 else torch.ones(n, total, dtype=torch.bool, device=x.device).tril(total - n)
        y = attend(q, k, v, mask)
        return self.out(y.transpose(-2, -3).flatten(-2))


def attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None = None,
           causal: bool = False) -> torch.Tensor:
    """SDPA on (..., heads, N, head_dim) with any leading dims (k, v broadcast over q's). The leading dims are
    flattened into one batch dim first: on CPU, SDPA's fused flash kernel takes 4-D inputs only, and a 5-D call
    falls back to the unfused math path (the decoder's and AQ-IDM's attention: BENCHMARKS.md)."""
    batch = q.shape[:-3]
    k, v = k.expand(*batch, *k.shape[-3:]), v.expand(*batch, *v.shape[-3:])
    q4, k4, v4 = (t.reshape(-1, *t.shape[-3:]) for t in (q, k, v))
    y = F.scaled_dot_product_attention(q4, k4, v4, attn_mask=mask, is_causal=causal)
    return y.reshape(*batch, *y.shape[-3:])


class KVCache:
    """The keys and values (..., heads, N, head_dim) of the tokens an `Attention.forward_cached` has seen so far."""

    def __init__(self):
        self.k: torch.Tensor | None = None
        self.v: torch.Tensor | None = None


class FeedForward(nn.Module):
    """Transformer FFN; `geglu` gates the hidden layer as in DiLA's ST-Transformer."""

    def __init__(self, dim: int, mult: float = 4.0, geglu: bool = False, dim_out: int | None = None):
        super().__init__()
        hidden = int(dim * mult)
        self.geglu = geglu
        self.up = nn.Linear(dim, 2 * hidden if geglu else hidden)
        self.down = nn.Linear(hidden, dim_out or dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.up(x)
        if self.geglu:
            h, gate = h.chunk(2, dim=-1)
            h = h * F.gelu(gate)
        else:
            h = F.gelu(h)
        return self.down(h)


class TransformerBlock(nn.Module):
    """Pre-norm self-attention then FFN."""

    def __init__(self, dim: int, heads: int, head_dim: int, ffn_mult: float = 4.0):
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = Attention(dim, heads, head_dim)
        self.ffn = FeedForward(dim, ffn_mult)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), mask=mask)
        return x + self.ffn(self.norm2(x))


class ResidualMLP(nn.Module):
    """in -> hidden, `depth` pre-norm residual MLP blocks, -> out (used per patch)."""

    def __init__(self, dim_in: int, hidden: int, dim_out: int, depth: int, mult: float = 2.0):
        super().__init__()
        self.inp = nn.Linear(dim_in, hidden)
        self.blocks = nn.ModuleList(
            nn.Sequential(nn.LayerNorm(hidden), nn.Linear(hidden, int(hidden * mult)), nn.SiLU(),
                          nn.Linear(int(hidden * mult), hidden))
            for _ in range(depth)
        )
        self.norm = nn.LayerNorm(hidden)
        self.outp = nn.Linear(hidden, dim_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.inp(x)
        for block in self.blocks:
            h = h + block(h)
        return self.outp(self.norm(h))


class TokenBatchNorm(nn.BatchNorm1d):
    """Per-channel standardisation of (..., C) tokens over every token of the batch, without affine (running
    statistics at eval)."""

    def __init__(self, dim: int, momentum: float = 0.1):
        super().__init__(dim, affine=False, momentum=momentum)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return super().forward(x.reshape(-1, x.shape[-1])).view_as(x)
