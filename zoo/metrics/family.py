"""What a metric family reads (EvalInputs) and returns (FamilyResult); families register in registry.METRICS."""
from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import torch

from zoo.metrics.common import chunks, feature_errors, model_device, rollouts, state_mse

# The latents that drive an EvalInputs rollout from each test window's true s_0: the inferred z_t (util's E_action,
# the rollout family's rollout/mse) or the training windows' mean latent at every step (util's E_constant).
ROLLOUT_LATENTS = ("inferred", "mean")


@dataclasses.dataclass
class FamilyResult:
    values: dict[str, float] = dataclasses.field(default_factory=dict)
    figures: dict[str, bytes] = dataclasses.field(default_factory=dict)  # name.png -> PNG bytes
    notes: list[str] = dataclasses.field(default_factory=list)  # one line per metric not reported, saying why


@dataclasses.dataclass
class RolloutErrors:
    """Per-window, per-step errors (N,T') on the CPU of the autoregressive rollout `lam.rollout(s[:,0], z)`."""

    state: torch.Tensor  # MSE of the predicted states against the true s[:,1:]
    # MSE of the decoded predicted states (anchor f[:,0]) against the true f[:,1:]; only for the inferred latents (no
    # family decodes the mean-latent rollout, and the decoder costs about as much as the FDM)
    feature: torch.Tensor | None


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
    feats_test: torch.Tensor  # (N,T,P,D)
    feats_train: torch.Tensor | None = None
    actions_test: torch.Tensor | None = None  # (N,T-1,A) in [-1, 1]
    labels_test: torch.Tensor | None = None  # (N,T-1) discrete actions
    episodes_test: Any = None  # (N,)
    frames_test: torch.Tensor | None = None  # (N,T,3,H,W) uint8
    label_names: Any = None
    chunk: int = 32
    name: str = "lam"
    run_config: Any = None  # the run's typed config (zoo.config.RunConfig), for planning: its data, loss, seed
    device: torch.device | str | None = None  # default: where the model already is
    _latents: torch.Tensor | None = None
    _mean_latent: torch.Tensor | None = None
    _rollouts: dict[str, RolloutErrors] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        self.device = torch.device(self.device) if self.device is not None else model_device(self.lam)

    @property
    def steps(self) -> int:
        return int(self.feats_test.shape[1]) - 1

    def latents(self) -> torch.Tensor:
        """The model's latents (N,T-1,dz) of the test windows, on the CPU (computed once)."""
        if self._latents is None:
            self._latents = infer_latents(self.lam, self.feats_test, self.chunk)
        return self._latents

    def mean_latent(self) -> torch.Tensor:
        """The mean latent (dz,) of the training windows, on the CPU (computed once); needs feats_train."""
        if self._mean_latent is None:
            if self.feats_train is None or len(self.feats_train) == 0:
                raise ValueError("mean_latent: no training windows (feats_train)")
            self._mean_latent = infer_latents(self.lam, self.feats_train, self.chunk).flatten(0, -2).mean(0)
        return self._mean_latent

    @torch.no_grad()
    def windows(self) -> Iterator[tuple[slice, torch.Tensor, torch.Tensor, torch.Tensor]]:
        """(part, features, states, latents) of each chunk of test windows, on the device."""
        for part in chunks(len(self.feats_test), self.chunk):
            f = self.feats_test[part].to(self.device).float()
            s = self.lam.states(f)
            yield part, f, s, self.lam.latents(s)

    @torch.no_grad()
    def rollout_errors(self, *latents: str) -> tuple[RolloutErrors, ...]:
        """The errors of the rollout from every test window's s_0 driven by each of `latents` (ROLLOUT_LATENTS).

        Each rollout runs once per window however many families read it; the ones not yet computed run together,
        concatenated along the batch. The inferred latents are `latents()` (computed once).
        """
        unknown = set(latents) - set(ROLLOUT_LATENTS)
        if unknown:
            raise ValueError(f"rollout_errors: {sorted(unknown)} are not among {ROLLOUT_LATENTS}")
        todo = [k for k in dict.fromkeys(latents) if k not in self._rollouts]
        if todo:
            z_all = self.latents()
            mean = self.mean_latent().to(self.device) if "mean" in todo else None
            state, feature = {k: [] for k in todo}, {k: [] for k in todo}
            for part in chunks(len(self.feats_test), self.chunk):
                f = self.feats_test[part].to(self.device).float()
                s, z = self.lam.states(f), z_all[part].to(self.device)
                zs = [z if k == "inferred" else mean.expand_as(z) for k in todo]
                for k, s_hat in zip(todo, rollouts(self.lam, s[:, 0], zs)):
                    state[k].append(state_mse(s_hat, s).cpu())
                    if k == "inferred":
                        feature[k].append(feature_errors(self.lam, f, s_hat).cpu())
            self._rollouts.update({k: RolloutErrors(torch.cat(state[k]), torch.cat(feature[k]) if feature[k] else None)
                                   for k in todo})
        return tuple(self._rollouts[k] for k in latents)
