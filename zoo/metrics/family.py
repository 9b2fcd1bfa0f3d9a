"""What a metric family reads (EvalInputs) and returns (FamilyResult); families register in registry.METRICS."""
from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import torch

from zoo.metrics.common import chunks, model_device


@dataclasses.dataclass
class FamilyResult:
    values: dict[str, float] = dataclasses.field(default_factory=dict)
    figures: dict[str, bytes] = dataclasses.field(default_factory=dict)  # name.png -> PNG bytes
    notes: list[str] = dataclasses.field(default_factory=list)  # one line per metric not reported, saying why


@torch.no_grad()
def infer_latents(lam, feats: torch.Tensor, chunk: int = 32) -> torch.Tensor:
    """Latent actions (N,T-1,dz) on the CPU for feature windows (N,T,P,D), in chunks on the LAM's device."""
    device = model_device(lam)
    return torch.cat([lam.latents(lam.states(feats[part].to(device).float())).cpu()
                      for part in chunks(len(feats), chunk)])


@dataclasses.dataclass
class EvalInputs:
    """A model in eval mode and its held-out windows (see `zoo.metrics.evaluate` for each field)."""

    lam: Any
    device: torch.device
    feats_test: torch.Tensor  # (N,T,P,D)
    feats_train: torch.Tensor | None = None
    actions_test: torch.Tensor | None = None  # (N,T-1,A) in [-1, 1]
    labels_test: torch.Tensor | None = None  # (N,T-1) discrete actions
    episodes_test: Any = None  # (N,)
    frames_test: torch.Tensor | None = None  # (N,T,3,H,W) uint8
    label_names: Any = None
    chunk: int = 32
    name: str = "lam"
    run_config: Any = None  # the whole run config, for families that need the run's data (planning); else None
    _latents: torch.Tensor | None = None

    @property
    def steps(self) -> int:
        return int(self.feats_test.shape[1]) - 1

    def latents(self) -> torch.Tensor:
        """The model's latents (N,T-1,dz) of the test windows, on the CPU (computed once)."""
        if self._latents is None:
            self._latents = infer_latents(self.lam, self.feats_test, self.chunk)
        return self._latents

    @torch.no_grad()
    def windows(self) -> Iterator[tuple[slice, torch.Tensor, torch.Tensor, torch.Tensor]]:
        """(part, features, states, latents) of each chunk of test windows, on the device."""
        for part in chunks(len(self.feats_test), self.chunk):
            f = self.feats_test[part].to(self.device).float()
            s = self.lam.states(f)
            yield part, f, s, self.lam.latents(s)
