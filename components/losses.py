"""Training objectives (paper Eq. 10-11) and DiLA's variant, as one weighted sum."""
from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F

from components.lam import LAMOutput

REC_FORMS = ("l2", "frame_l2", "mse")


@dataclasses.dataclass
class LossConfig:
    form: str = "paper"  # paper | dila
    rec: str = "l2"  # L_rec: l2 (||f - f_hat||_2 per patch token) | frame_l2 (per frame, P x D) | mse
    lambda_r: float = 2.0
    lambda_g: float = 0.05
    lambda_a: float = 0.05
    lambda_s: float = 0.001
    lambda_v: float = 0.01
    lambda_c: float = 0.0  # VICReg's covariance term on z (not in the paper; docs/learning.md)
    lambda_rollout: float = 0.0  # the free-running rollout's state error over the window (not in the paper)
    sigma: float = 1.0  # variance hinge target std
    grid_stopgrad: bool = False  # L_grid's target Δs held fixed: the FDM chases the states, the adapter is not
                                 # pulled to shrink Δs (docs/learning.md)
    motion_threshold: float = 0.01  # dila: the symmetry term only on transitions that move

    def __post_init__(self):
        if self.form not in ("paper", "dila"):
            raise ValueError(f"loss.form='{self.form}' is unknown: use paper or dila")
        if self.rec not in REC_FORMS:
            raise ValueError(f"loss.rec='{self.rec}' is unknown: use {', '.join(REC_FORMS)}")
        for key in ("lambda_r", "lambda_g", "lambda_a", "lambda_s", "lambda_v", "lambda_c", "lambda_rollout"):
            if getattr(self, key) < 0:
                raise ValueError(f"loss.{key}={getattr(self, key)} is negative: loss weights must be >= 0")


def reconstruction(f_hat: torch.Tensor, f: torch.Tensor, form: str = "l2") -> torch.Tensor:
    """L_rec on (B,T',P,D): the L2 distance per patch token (l2) or per frame (frame_l2), or the MSE.

    Per token, the norm's gradient has the same size on every patch however small its error, and its minimiser
    under uncertainty is a median: "no change" on the many static patches, so a weakly informative z earns nothing.
    Per frame (the patches' errors in one norm) the gradient's direction is the MSE's, which rewards any partial
    information (docs/learning.md)."""
    if form == "l2":
        return (f_hat - f).norm(dim=-1).mean()
    if form == "frame_l2":
        return (f_hat - f).flatten(-2).norm(dim=-1).mean()
    return F.mse_loss(f_hat, f)


def _regression(pred: torch.Tensor, target: torch.Tensor, form: str) -> torch.Tensor:
    """The paper's SmoothL1, or DiLA's MSE (`loss.form=dila`)."""
    return F.smooth_l1_loss(pred, target) if form == "paper" else F.mse_loss(pred, target)


def grid(ds_hat: torch.Tensor, ds: torch.Tensor, form: str = "paper") -> torch.Tensor:
    """L_grid: the FDM's residual against the true state transition."""
    return _regression(ds_hat, ds, form)


def rollout(s_roll: torch.Tensor, s_next: torch.Tensor, form: str = "paper") -> torch.Tensor:
    """L_rollout: the FDM's own multi-step rollout against the true states. Teacher forcing alone never shows the FDM
    its own drift, which is what U(h) and the rollout MSE score past one step (TD-MPC's multi-step latent loss is
    the same idea)."""
    return _regression(s_roll, s_next, form)


def action_consistency(z_pred: torch.Tensor, z: torch.Tensor, form: str = "paper") -> torch.Tensor:
    """L_act: the IDM must recover the same action from the predicted state. The true transition's latent is the
    target and the IDM's weights are fixed in this pass (our interpretation; LAM._infer_frozen), so this term trains
    the FDM to make the action recoverable."""
    return _regression(z_pred, z.detach(), form)


def symmetry(z: torch.Tensor, z_bwd: torch.Tensor, ds: torch.Tensor, cfg: LossConfig) -> torch.Tensor:
    """L_sym: forward and reversed transitions should give opposite latents."""
    if cfg.form == "paper":
        return z.norm(dim=-1).mean() + (F.cosine_similarity(z, z_bwd, dim=-1) + 1).mean()
    moving = (ds.abs().mean(dim=(-1, -2)) > cfg.motion_threshold).float()  # (B,T')
    squared = (z + z_bwd).pow(2).mean(-1)
    return (squared * moving).sum() / moving.sum().clamp(min=1)


def variance(z: torch.Tensor, cfg: LossConfig) -> torch.Tensor:
    """L_var: a hinge on each latent dimension's std across the batch (paper), or DiLA's exp(-10 std)."""
    std = z.flatten(0, -2).std(dim=0)
    if cfg.form == "paper":
        return F.relu(cfg.sigma - std).mean()
    return torch.exp(-10 * std).mean()


def covariance(z: torch.Tensor) -> torch.Tensor:
    """VICReg's covariance term: squared off-diagonal covariances of z across the batch, over dz. The variance hinge
    can be met by a few directions; this spreads z over its dimensions instead of letting them repeat one another."""
    flat = z.flatten(0, -2)
    flat = flat - flat.mean(0)
    cov = flat.T @ flat / max(len(flat) - 1, 1)
    off = cov - torch.diag(torch.diagonal(cov))
    return off.pow(2).sum() / z.shape[-1]


def lam_loss(out: LAMOutput, cfg: LossConfig) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The weighted total and each term (unweighted), for logging."""
    ds = out.s[:, 1:] - out.s[:, :-1]
    zero = out.z.new_zeros(())
    terms = {
        "rec_loss": zero if out.f_hat is None else reconstruction(out.f_hat, out.f_next, cfg.rec),
        "grid_loss": grid(out.ds_hat, ds.detach() if cfg.grid_stopgrad else ds, cfg.form),
        "action_loss": zero if out.z_pred is None else action_consistency(out.z_pred, out.z, cfg.form),
        "sym_loss": zero if out.z_bwd is None else symmetry(out.z, out.z_bwd, ds, cfg),
        "var_loss": variance(out.z, cfg),
        "cov_loss": covariance(out.z) if cfg.lambda_c > 0 else zero,
        "rollout_loss": zero if out.s_roll is None else rollout(out.s_roll, out.s[:, 1:], cfg.form),
    }
    total = (cfg.lambda_r * terms["rec_loss"] + cfg.lambda_g * terms["grid_loss"] + cfg.lambda_a * terms["action_loss"]
             + cfg.lambda_s * terms["sym_loss"] + cfg.lambda_v * terms["var_loss"] + cfg.lambda_c * terms["cov_loss"]
             + cfg.lambda_rollout * terms["rollout_loss"] + out.aux)
    return total, terms
