"""The latent action model: encoder -> processor -> adapter -> IDM -> FDM -> decoder (docs/design.md section 1)."""
from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import nn

from registry import Dims, Part

PARTS = ("processor", "adapter", "idm", "fdm", "decoder")  # the trainable parts, as counted by `zoo list`


@dataclass
class LAMOutput:
    """What the losses need from one teacher-forced pass. T' = T - 1 transitions."""

    f_next: torch.Tensor  # (B,T',P,D) true next features
    f_hat: torch.Tensor | None  # (B,T',P,D) reconstructed next features (None: not decoded)
    s: torch.Tensor  # (B,T,P,ds) states
    ds_hat: torch.Tensor  # (B,T',P,ds) predicted residuals
    s_hat: torch.Tensor  # (B,T',P,ds) predicted next states
    z: torch.Tensor  # (B,T',dz) latent actions
    z_pred: torch.Tensor | None  # (B,T',dz) IDM on (s_t, s_hat_{t+1}): latent action consistency
    z_bwd: torch.Tensor | None  # (B,T',dz) IDM on the reversed transition: symmetry
    aux: torch.Tensor  # bottleneck loss (0 without one)
    s_roll: torch.Tensor | None = None  # (B,T',P,ds) free-running rollout from s_0 with the inferred z


class LAM(nn.Module):
    """A latent action model assembled from registry components, one typed part per slot."""

    def __init__(self, parts: Mapping[str, Part], dims: Dims):
        """`parts`: each slot's typed component (zoo.config.RunConfig.parts, or registry `SLOTS[slot].config`)."""
        super().__init__()
        self.dims, self.parts = dims, dict(parts)
        self.frozen: set[str] = set()
        self.encoder = parts["encoder"].build(dims)
        self.processor = parts["processor"].build(dims)
        self.adapter = parts["adapter"].build(dims)
        self.idm = parts["idm"].build(dims)
        self.bottleneck = parts["bottleneck"].build(dims)
        self.fdm = parts["fdm"].build(dims)
        self.decoder = parts["decoder"].build(dims)

    @torch.no_grad()
    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        """Frames (B,T,3,H,W) uint8 -> frozen features (B,T,P,D)."""
        return self.encoder(frames)

    def states(self, f: torch.Tensor) -> torch.Tensor:
        return self.adapter(self.processor(f))

    def infer(self, s_prev: torch.Tensor, s_next: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Latent actions and the bottleneck's loss."""
        return self.bottleneck(self.idm(s_prev, s_next))

    def _infer_frozen(self, s_prev: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        """The IDM with its weights held fixed: L_act's gradient reaches the FDM through s_next only, so the IDM is
        not rewarded for ignoring the difference between true and predicted states (which collapses z)."""
        from torch.func import functional_call

        def frozen(module):
            return {k: v.detach() for k, v in [*module.named_parameters(), *module.named_buffers()]}

        z = functional_call(self.idm, frozen(self.idm), (s_prev, s_next))
        return functional_call(self.bottleneck, frozen(self.bottleneck), (z,))[0]

    def latents(self, s: torch.Tensor) -> torch.Tensor:
        """One latent action per transition of a state sequence (B,T,P,ds) -> (B,T-1,dz)."""
        return self.infer(s[:, :-1], s[:, 1:])[0]

    def rollout(self, s_first: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Autoregressive: s_hat_{t+1} = s_hat_t + F(s_hat_{<=t}, z_{<=t}); returns (B,T',P,ds).

        One FDM frame per step: `fdm.step` caches what the causal FDM has computed for the earlier frames, so this
        equals re-running `fdm` on the whole history at every step, in linear rather than quadratic time."""
        s, cache, out = s_first, None, []
        for t in range(z.shape[1]):  # inherently sequential
            ds_hat, cache = self.fdm.step(s, z[:, t], cache)
            s = s + ds_hat
            out.append(s)
        return torch.stack(out, 1)

    def forward(self, f: torch.Tensor, consistency: bool = True, symmetry: bool = True,
                reconstruct: bool = True, rollout: bool = False) -> LAMOutput:
        """Teacher forcing on features f (B,T,P,D): every transition uses the true s_t.
        `consistency` / `symmetry` / `reconstruct` False skip the extra IDM passes and the decoder whose loss
        weight is 0; `rollout` True adds the FDM's free-running rollout over the window (its own predictions fed
        back), for the multi-step loss."""
        s = self.states(f)
        s_prev, s_next = s[:, :-1], s[:, 1:]
        z, aux = self.infer(s_prev, s_next)
        ds_hat = self.fdm(s_prev, z)
        s_hat = s_prev + ds_hat
        f_hat = self.decoder(s_hat, f[:, 0]) if reconstruct else None
        z_pred = self._infer_frozen(s_prev, s_hat) if consistency else None
        z_bwd = self.infer(s_next, s_prev)[0] if symmetry else None
        s_roll = self.rollout(s[:, 0], z) if rollout else None
        return LAMOutput(f[:, 1:], f_hat, s, ds_hat, s_hat, z, z_pred, z_bwd, aux, s_roll)

    def with_fresh_idm(self, seed: int = 0) -> LAM:
        """The same model with a re-initialised IDM and bottleneck (every other part shared): the probe's chance."""
        clone = copy.copy(self)
        clone._modules = dict(self._modules)  # a shallow copy would otherwise share (and overwrite) the parts
        device = next(self.parameters()).device
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            clone.idm = self.parts["idm"].build(self.dims).to(device)
            clone.bottleneck = self.parts["bottleneck"].build(self.dims).to(device)
        clone.train(self.training)
        return clone

    def part_params(self, trainable_only: bool = False) -> dict[str, int]:
        """Parameter count per trainable part (the bottleneck counts with the IDM)."""
        def count(module: nn.Module) -> int:
            return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)

        parts = {name: count(getattr(self, name)) for name in PARTS}
        parts["idm"] += count(self.bottleneck)
        return parts

    def freeze(self, parts) -> None:
        """Fix parts' weights, and keep them in eval mode: a frozen IDM's dropout or batch statistics must not
        change its latents while the other parts train."""
        for name in parts:
            self.frozen.update({name, "bottleneck"} if name == "idm" else {name})
        for name in self.frozen:
            getattr(self, name).requires_grad_(False)
        self.train(self.training)

    def train(self, mode: bool = True) -> LAM:
        super().train(mode)
        for name in self.frozen:
            getattr(self, name).eval()
        return self
