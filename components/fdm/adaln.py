"""AdaLN-FDM (paper Tab. 13) and, as `variant: dila`, the FiLM-conditioned FDM used in DiLA."""
from __future__ import annotations

import dataclasses
import enum

import torch
import torch.nn.functional as F
from torch import nn

from components.fdm.backbone import BackboneConfig, Block, FDMBackbone, per_frame
from components.layers import KVCache
from registry import FDMS, ConfigError, Dims


class AdaLNVariant(str, enum.Enum):
    adaln = "adaln"  # adaLN (scale, shift, gate) on every sublayer, the B.8 AdaLN-FDM (~18M)
    dila = "dila"  # DiLA's FDM: zero-init FiLM on the FFN sublayers + the action appended as a token (~8M)


@dataclasses.dataclass
class AdaLNFDMConfig(BackboneConfig):
    """Backbone sizes, the variant, and the std of the adaLN modulation weights at init.

    Paper-scale defaults are the shared 18M backbone; `fdm=dila` sets DiLA's smaller sizes (hidden 256, 8 x 32)
    under its `scales.paper`.
    """

    variant: AdaLNVariant = AdaLNVariant.adaln
    # adaLN-Zero zero-inits the modulation, which would make z invisible at init (and every block an identity);
    # instead the weights start small, so gates are ~0 but z already has a small effect.
    mod_init_std: float = 1e-3


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return x * (1 + scale) + shift


class AdaLNBlock(Block):
    """Every sublayer of the block (spatial attn, FFN, temporal attn, FFN) gets a (shift, scale, gate) from z_t."""

    def __init__(self, cfg: AdaLNFDMConfig, dims: Dims):
        super().__init__(cfg)
        self.mod = nn.Linear(dims.latent, 12 * cfg.hidden)  # from z directly: 4 sublayers x (shift, scale, gate)
        nn.init.normal_(self.mod.weight, std=cfg.mod_init_std)
        nn.init.zeros_(self.mod.bias)

    def forward(self, x: torch.Tensor, z: torch.Tensor, kv: KVCache | None = None):
        m = self.mod(F.silu(z)).unsqueeze(2).chunk(12, dim=-1)  # each (B,T',1,C): per frame, broadcast on patches
        x = x + m[2] * per_frame(self.s_attn, modulate(self.s_norm(x), m[0], m[1]))
        x = x + m[5] * self.s_ffn(modulate(self.s_ffn_norm(x), m[3], m[4]))
        # the modulation is per frame and elementwise, so the temporal layer stays causal
        x = x + m[8] * self.time_attention(modulate(self.t_norm(x), m[6], m[7]), kv)
        x = x + m[11] * self.t_ffn(modulate(self.t_ffn_norm(x), m[9], m[10]))
        return x, z


class DiLABlock(Block):
    """The fixed action token joins each frame's spatial attention; FiLM (1 + alpha, beta) from z_t on both FFNs."""

    def __init__(self, cfg: AdaLNFDMConfig, dims: Dims):
        super().__init__(cfg)
        self.film = nn.Linear(dims.latent, 4 * cfg.hidden)  # (alpha, beta) for the spatial and temporal FFN
        # DiLA's zero-init FiLM: the modulation starts as the identity; z acts at init through the action token
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)

    def forward(self, x: torch.Tensor, c, kv: KVCache | None = None):
        z, a = c
        alpha_s, beta_s, alpha_t, beta_t = self.film(z).unsqueeze(2).chunk(4, dim=-1)
        tokens = torch.cat([x, a.unsqueeze(2)], dim=2)  # (B,T',P+1,C): patches + frame t's action token
        x = x + per_frame(self.s_attn, self.s_norm(tokens))[:, :, :-1]  # the token is re-appended, never updated
        x = x + self.s_ffn(modulate(self.s_ffn_norm(x), beta_s, alpha_s))
        x = x + self.time_attention(self.t_norm(x), kv)
        x = x + self.t_ffn(modulate(self.t_ffn_norm(x), beta_t, alpha_t))
        return x, c


def _variant(cfg: AdaLNFDMConfig) -> AdaLNVariant:
    try:
        return AdaLNVariant(cfg.variant)
    except ValueError:
        choices = ", ".join(v.value for v in AdaLNVariant)
        raise ConfigError(f"fdm.variant: '{cfg.variant}' is not one of {choices}") from None


@FDMS.register("adaln", config=AdaLNFDMConfig)
class AdaLNFDM(FDMBackbone):
    """AdaLN-FDM: z_t modulates the normalised patch tokens; `variant: dila` is DiLA's FiLM + action-token FDM."""

    def __init__(self, cfg: AdaLNFDMConfig, dims: Dims):
        super().__init__(cfg, dims)
        self.variant = _variant(cfg)
        if self.variant is AdaLNVariant.dila:
            self.token = nn.Linear(dims.latent, cfg.hidden)  # z_t -> the action token appended to frame t

    def make_block(self, cfg: AdaLNFDMConfig, dims: Dims) -> Block:
        return DiLABlock(cfg, dims) if _variant(cfg) is AdaLNVariant.dila else AdaLNBlock(cfg, dims)

    def condition(self, z: torch.Tensor):
        if self.variant is AdaLNVariant.dila:
            return z, self.token(z)
        return z
