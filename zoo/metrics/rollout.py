"""Multi-step rollout and teacher-forcing feature MSE (paper App. B.5; docs/design.md section 4 `rollout/*`, `tf/mse`).

Rollout: from the first true state s_0 and the latents z inferred on the true window, the FDM predicts states
autoregressively (`lam.rollout`), each predicted state is decoded to encoder features with the first frame's
features as the anchor (`lam.decoder(s_hat, f[:,0])`), and compared with the true features f[:,1:]. For each
window the per-step MSE (over patches x D) is averaged over the first k steps; `rollout/mse@k` is the mean over
windows and `rollout/mse@k_std` the population std over windows. Horizons k > T-1 are skipped (no key).

Teacher forcing: `lam(f)` (every transition from the true s_t), MSE of f_hat against f[:,1:]; `tf/mse` is the mean
over windows, `tf/mse_std` the std over windows.

The family reads the rollout from `EvalInputs.rollout_errors`, shared with the `util` family (one rollout per window).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from registry import METRICS
from zoo.metrics.common import (
    DEFAULT_HORIZONS,
    HorizonsConfig,
    chunks,
    feature_errors,
    model_device,
    skipped_note,
    to_numpy,
    valid_horizons,
)
from zoo.metrics.family import EvalInputs, FamilyResult


@torch.no_grad()
def teacher_forcing_errors(lam, f: torch.Tensor, s: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """Per-window teacher-forcing feature MSE (N,): every step from the true state, s_hat_{t+1} = s_t + F(s_{<=t},
    z_{<=t}) as in `LAM.forward`, decoded; from the states s and latents z already computed for the rollouts."""
    s_prev = s[:, :-1]
    return feature_errors(lam, f, s_prev + lam.fdm(s_prev, z)).mean(1)  # every step has as many features


def rollout_from_errors(err, horizons: Sequence[int] = DEFAULT_HORIZONS) -> dict[str, float]:
    """`rollout/mse@k` and `rollout/mse@k_std` from per-window, per-step errors (N,T'); k > T' skipped."""
    err = to_numpy(err).astype(np.float64)
    keep, _ = valid_horizons(horizons, err.shape[1])
    out = {}
    for k in keep:
        per_window = err[:, :k].mean(1)
        out[f"rollout/mse@{k}"] = float(per_window.mean())
        out[f"rollout/mse@{k}_std"] = float(per_window.std())
    return out


def teacher_forcing_from_errors(err) -> dict[str, float]:
    err = to_numpy(err).astype(np.float64).reshape(-1)
    return {"tf/mse": float(err.mean()), "tf/mse_std": float(err.std())}


@torch.no_grad()
def rollout_mse(lam, f: torch.Tensor, s: torch.Tensor | None = None, z: torch.Tensor | None = None,
                horizons: Sequence[int] = DEFAULT_HORIZONS, chunk: int = 64) -> dict[str, float]:
    """`rollout/mse@k`, `rollout/mse@k_std` for k <= T-1, plus `tf/mse`, `tf/mse_std`, on features f (N,T,P,D).

    s (N,T,P,ds) and z (N,T-1,dz) default to `lam.states(f)` and `lam.latents(s)`; pass them to reuse work.
    Runs on the LAM's device in chunks of `chunk` windows; set `lam.eval()` first.
    """
    device = model_device(lam)
    roll, tf = [], []
    for part in chunks(len(f), chunk):
        fc = f[part].to(device).float()
        sc = lam.states(fc) if s is None else s[part].to(device).float()
        zc = lam.latents(sc) if z is None else z[part].to(device).float()
        roll.append(feature_errors(lam, fc, lam.rollout(sc[:, 0], zc)).cpu())
        tf.append(teacher_forcing_errors(lam, fc, sc, zc).cpu())
    return {**rollout_from_errors(torch.cat(roll), horizons), **teacher_forcing_from_errors(torch.cat(tf))}


@METRICS.register("rollout", config=HorizonsConfig, keys=("rollout/mse@*", "tf/mse", "tf/mse_std"))
def rollout_family(inputs: EvalInputs, cfg: HorizonsConfig) -> FamilyResult:
    """Feature MSE of h-step autoregressive rollouts and of teacher forcing."""
    (roll,) = inputs.rollout_errors("inferred")
    z_all = inputs.latents()
    tf = []
    for part in chunks(len(inputs.feats_test), inputs.chunk):
        f = inputs.feats_test[part].to(inputs.device).float()
        tf.append(teacher_forcing_errors(inputs.lam, f, inputs.lam.states(f), z_all[part].to(inputs.device)).cpu())
    values = {**rollout_from_errors(roll.feature, cfg.horizons), **teacher_forcing_from_errors(torch.cat(tf))}
    return FamilyResult(values, notes=skipped_note("rollout/mse", cfg.horizons, inputs.steps))
