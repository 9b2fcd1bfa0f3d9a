"""Latent action utilization U(h) (paper App. B.8; docs/design.md section 4 `util/*`).

    E_action(h)   = 1/h sum_{i=1..h} MSE(s_hat_i, s_i)   autoregressive rollout from s_0 driven by the inferred z_t
    E_constant(h) = the same, with every z_t replaced by the training-set mean latent c
    U(h)          = (E_constant(h) - E_action(h)) / E_constant(h) * 100

MSE is over the state tensor (patches x ds) of a step; E(h) is the mean over the test windows of the per-window
mean over the first h steps (all windows have the same length, so this equals the mean over windows and steps).
A horizon larger than the number of transitions T-1 of the windows cannot be evaluated: it is skipped (no key),
and `evaluate` reports it in its notes. U is NaN where E_constant is 0 (no error to reduce).

The family reads both rollouts from `EvalInputs.rollout_errors`, which runs each once per window in one batch and
shares the inferred-z one with the `rollout` family.

Protocol (not enforced here): encoder, adapter and IDM frozen from one pretrained model, only the FDM trained;
4 FDM training seeds, each evaluated with this function.
"""
from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np
import torch

from registry import METRICS
from zoo.analysis.chance import Chance
from zoo.metrics.common import (
    DEFAULT_HORIZONS,
    HorizonsConfig,
    chunks,
    model_device,
    rollouts,
    skipped_note,
    state_mse,
    to_numpy,
    valid_horizons,
)
from zoo.metrics.family import EvalInputs, FamilyResult


@torch.no_grad()
def state_errors(lam, s: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """Per-window, per-step state MSE (N,T') of `lam.rollout(s[:,0], z)` against the true s[:,1:]."""
    return state_mse(lam.rollout(s[:, 0], z), s)


@torch.no_grad()
def utilization_errors(lam, s: torch.Tensor, z: torch.Tensor, z_mean: torch.Tensor,
                       chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(err_action, err_constant), each (N,T'): rollouts with the inferred z and with z_mean at every step (both in
    one batch)."""
    device = model_device(lam)
    z_mean = torch.as_tensor(z_mean, dtype=torch.float32).reshape(-1).to(device)
    act, const = [], []
    for part in chunks(len(s), chunk):
        sc, zc = s[part].to(device).float(), z[part].to(device).float()
        s_act, s_const = rollouts(lam, sc[:, 0], [zc, z_mean.expand_as(zc)])
        act.append(state_mse(s_act, sc).cpu())
        const.append(state_mse(s_const, sc).cpu())
    return torch.cat(act).double().numpy(), torch.cat(const).double().numpy()


def utilization_from_errors(err_action, err_constant, horizons: Sequence[int] = DEFAULT_HORIZONS) -> dict[str, float]:
    """U(h), E_action(h), E_constant(h) from per-window, per-step errors (N,T'); horizons > T' are skipped."""
    err_action, err_constant = to_numpy(err_action).astype(np.float64), to_numpy(err_constant).astype(np.float64)
    if err_action.shape != err_constant.shape or err_action.ndim != 2:
        raise ValueError(f"utilization: error arrays must both be (N,T'), got {err_action.shape} and "
                         f"{err_constant.shape}")
    keep, _ = valid_horizons(horizons, err_action.shape[1])
    out = {}
    for h in keep:
        e_act = float(err_action[:, :h].mean(1).mean())
        e_const = float(err_constant[:, :h].mean(1).mean())
        out[f"util/U@{h}"] = (e_const - e_act) / e_const * 100.0 if e_const > 0 else float("nan")
        out[f"util/E_action@{h}"] = e_act
        out[f"util/E_constant@{h}"] = e_const
    return out


def utilization(lam, s: torch.Tensor, z: torch.Tensor, z_mean: torch.Tensor,
                horizons: Sequence[int] = DEFAULT_HORIZONS, chunk: int = 64) -> dict[str, float]:
    """`util/U@h`, `util/E_action@h`, `util/E_constant@h` for each h <= T-1 (larger h skipped: no key).

    s (N,T,P,ds) true states, z (N,T-1,dz) inferred latents, z_mean (dz,) the training-set mean latent. The
    rollout runs on the LAM's device in chunks of `chunk` windows, under no_grad; set `lam.eval()` first.
    """
    err_action, err_constant = utilization_errors(lam, s, z, z_mean, chunk)
    return utilization_from_errors(err_action, err_constant, horizons)


UTIL_MARGIN = 5.0  # points of U: under THRESHOLD's 10 of 100, so the fraction decides while chance is 0


def utilization_chance(key: str) -> Chance | None:
    """U@h is at chance at 0 (the inferred latents steer no better than the mean latent), at its ceiling at 100 %."""
    if not re.fullmatch(r"util/U_\d+", key):
        return None
    # learned is asked at one step, where every conditioning steers if it steers at all; a longer horizon's U at 0
    # is then a measured outcome (App. B.8: AdaLN's U falls off with h)
    return Chance(key, 0.0, 100.0, UTIL_MARGIN, Chance("util/U_1", 0.0, 100.0, UTIL_MARGIN))


@METRICS.register("util", config=HorizonsConfig, keys=("util/U@*", "util/E_action@*", "util/E_constant@*"),
                  chance=utilization_chance, higher=("util/U_*",))
def utilization_family(inputs: EvalInputs, cfg: HorizonsConfig) -> FamilyResult:
    """Action utilization U(h): how much the inferred latents beat the mean latent in an h-step rollout."""
    if inputs.feats_train is None or len(inputs.feats_train) == 0:
        return FamilyResult(notes=[("util/*: not reported: no training windows for the mean latent of the constant "
                                   "baseline")])
    act, const = inputs.rollout_errors("inferred", "mean")
    values = utilization_from_errors(act.state, const.state, cfg.horizons)
    return FamilyResult(values, notes=skipped_note("util/{U,E_action,E_constant}", cfg.horizons, inputs.steps))
