"""Latent action diversity (paper App. B.2; docs/design.md section 4 `spectrum/*`).

Z (N,dz), one latent per window (the paper takes one target transition of each of 1000 16-frame windows), is
centred across samples; its singular values sigma_1 >= ... >= sigma_r give
- RankMe (Garrido et al. 2023): exp(-sum_i p_i log p_i), p_i = sigma_i / sum_j sigma_j + 1e-7 (`spectrum/rankme`);
  it lies in [1, min(N-1, dz)] up to the epsilon;
- the normalised log spectrum log(sigma_i / sigma_1), drawn by `spectrum_figure` (slower decay = more diverse).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import torch

from registry import METRICS
from zoo.metrics.common import figure_png, new_figure
from zoo.metrics.family import EvalInputs, FamilyResult, infer_latents

EPS = 1e-7


def singular_values(z) -> np.ndarray:
    """Singular values (descending, float64) of the centred matrix z (N,dz)."""
    z = torch.as_tensor(z).detach().to("cpu", torch.float64).reshape(len(z), -1)
    return torch.linalg.svdvals(z - z.mean(0, keepdim=True)).numpy()


def rankme(z) -> float:
    """RankMe effective rank of the centred z (N,dz)."""
    sigma = singular_values(z)
    if sigma.sum() <= 0:
        return 1.0  # every latent identical: one (degenerate) direction by convention
    p = sigma / sigma.sum() + EPS
    return float(np.exp(-(p * np.log(p)).sum()))


def normalised_log_spectrum(z) -> np.ndarray:
    """log(sigma_i / sigma_1) for the min(N-1, dz) singular values the centred z (N,dz) can have (centring removes
    one direction); values that are numerically zero are floored at 1e-12 * sigma_1."""
    sigma = singular_values(z)[: max(1, len(z) - 1)]
    top = sigma[0] if len(sigma) and sigma[0] > 0 else 1.0
    return np.log(np.maximum(sigma / top, 1e-12))


def spectrum_metrics(z) -> dict[str, float]:
    return {"spectrum/rankme": rankme(z)}


def spectrum_figure(latents: Mapping[str, object], title: str = "Latent action spectrum") -> bytes:
    """PNG of log(sigma_i / sigma_1) against i for each named latent matrix (name -> (N,dz))."""
    fig = new_figure(5.0, 3.6)
    ax = fig.add_subplot()
    for name, z in latents.items():
        curve = normalised_log_spectrum(z)
        ax.plot(np.arange(1, len(curve) + 1), curve, label=f"{name} (RankMe {rankme(z):.1f})")
    ax.set_xlabel("singular value index i")
    ax.set_ylabel(r"$\log(\sigma_i / \sigma_1)$")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if latents:
        ax.legend(fontsize=8)
    return figure_png(fig)


@dataclasses.dataclass
class SpectrumConfig:
    step: int = -1  # which transition of each window gives its one latent (default the last)


@METRICS.register("spectrum", config=SpectrumConfig, keys=("spectrum/rankme", "spectrum/rankme_random_idm"),
                  higher=("spectrum/rankme*",), references=lambda key: ("spectrum/rankme_random_idm",) * (
                      key == "spectrum/rankme"), reference_keys=("spectrum/*_random_idm",))
def spectrum_family(inputs: EvalInputs, cfg: SpectrumConfig) -> FamilyResult:
    """RankMe of one latent per window and its singular value spectrum, beside a re-initialised IDM's RankMe."""
    z_one = inputs.latents()[:, cfg.step]  # the paper's 1000 x dz matrix
    values = spectrum_metrics(z_one)
    z_random = infer_latents(inputs.lam.with_fresh_idm(), inputs.feats_test, inputs.chunk)[:, cfg.step]
    values["spectrum/rankme_random_idm"] = spectrum_metrics(z_random)["spectrum/rankme"]
    notes = []
    if len(z_one) - 1 < z_one.shape[-1]:
        notes.append(f"spectrum/rankme: only {len(z_one)} windows for dz={z_one.shape[-1]}: the rank is at most "
                     f"{len(z_one) - 1}")
    return FamilyResult(values, {"spectrum.png": spectrum_figure({inputs.name: z_one})}, notes)
