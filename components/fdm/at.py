"""AT-FDM, the paper's Action Token FDM (Sec. 3.2, Eq. 7-9)."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from components.fdm.backbone import BackboneConfig, Block, FDMBackbone, per_frame
from components.layers import FeedForward, KVCache
from registry import FDMS, Dims


@dataclasses.dataclass
class ATFDMConfig(BackboneConfig):
    """Backbone sizes, the gate's initial value (public config `action_gate_init: -1.0`), the action FFN's width.

    *(interpretation)* FFN_a acts on the single action token and the last block has none (its output would be
    unused). At x3 AT-FDM is ~18.3M (paper Tab. 3: 18M) and the act_lam / at_fdm_only totals land within 1% of
    the paper's 54.6M / 78.7M; the backbone's x4 would give ~19.2M.
    """

    gate_init: float = -1.0
    action_ffn_mult: float = 3.0


class ActionConditioningBlock(Block):
    """One ACB (Eq. 7-9) followed by the backbone's causal temporal layer on the state tokens.

        [s~, a~] = [s, a] + SA(LN([s, a]))                           spatial, per frame, P + 1 tokens
        gamma, beta = h(a~)
        s' = s~ + sigmoid(gate) * (gamma * LN(s~) + beta) + FFN_s(LN(s~))
        a' = a~ + FFN_a(LN(a~))                                        (not in the last block)
    """

    def __init__(self, cfg: ATFDMConfig, dims: Dims):
        super().__init__(cfg)
        d = cfg.hidden
        self.gate = nn.Parameter(torch.tensor(float(cfg.gate_init)))  # g_l, a learned scalar per block
        self.h = nn.Linear(d, 2 * d)  # the modulation function h(a~) -> (gamma, beta)
        self.mod_norm = nn.LayerNorm(d, elementwise_affine=False)  # gamma, beta are the affine
        self.a_norm, self.a_ffn = nn.LayerNorm(d), FeedForward(d, cfg.action_ffn_mult)

    def forward(self, s: torch.Tensor, a: torch.Tensor, kv: KVCache | None = None):
        x = torch.cat([s, a.unsqueeze(2)], dim=2)  # (B,T',P+1,C)
        x = x + per_frame(self.s_attn, self.s_norm(x))
        s, a = x[:, :, :-1], x[:, :, -1]
        gamma, beta = self.h(a).unsqueeze(2).chunk(2, dim=-1)  # (B,T',1,C) each
        s = s + torch.sigmoid(self.gate) * (gamma * self.mod_norm(s) + beta) + self.s_ffn(self.s_ffn_norm(s))
        if self.a_ffn is not None:
            a = a + self.a_ffn(self.a_norm(a))
        return self.temporal(s, a, kv), a


@FDMS.register("at", config=ATFDMConfig)
class ATFDM(FDMBackbone):
    """AT-FDM (paper): an action token per frame co-evolves with the states and FiLM-modulates them, gated per block.

    a_0 = f_proj(z_t) is one token per frame; block l is `self.blocks[l]` (an `ActionConditioningBlock`) and its
    gate scalar g_l is `self.blocks[l].gate` (sigmoid(g_l) = sigmoid(gate_init) at init). The action token is
    updated only within its own frame, never across frames, so `step` keeps no action-token state: the backbone's
    cached temporal keys and values are the whole context.
    """

    def __init__(self, cfg: ATFDMConfig, dims: Dims):
        super().__init__(cfg, dims)
        self.f_proj = nn.Linear(dims.latent, cfg.hidden)
        # the head reads only the states, so the last block's action update would be unused (and get no gradient)
        self.blocks[-1].a_norm = self.blocks[-1].a_ffn = None

    def make_block(self, cfg: ATFDMConfig, dims: Dims) -> Block:
        return ActionConditioningBlock(cfg, dims)

    def condition(self, z: torch.Tensor) -> torch.Tensor:
        return self.f_proj(z)  # (B,T',C)
