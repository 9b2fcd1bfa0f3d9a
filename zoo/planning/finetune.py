"""Joint finetuning of the action adapter and the FDM (paper App. B.9): the adapter replaces the IDM, and both are
trained with L_rec + L_grid on windows of real trajectories; encoder, state adapter and decoder stay fixed."""
from __future__ import annotations

import dataclasses

import torch

from components.lam import LAM
from components.losses import LossConfig, grid, reconstruction
from zoo.optim import AdamW
from zoo.planning.adapter import ActionAdapter


@dataclasses.dataclass
class FinetuneConfig:
    steps: int = 3000
    lr: float = 1.0e-4  # AdamW, as in the paper
    weight_decay: float = 1.0e-5
    batch_size: int = 8
    grad_clip: float = 1.0

    def __post_init__(self):
        if self.steps < 0 or self.batch_size < 1:
            raise ValueError("finetune.steps must be >= 0 and finetune.batch_size >= 1")


def finetune(lam: LAM, adapter: ActionAdapter, feats: torch.Tensor, actions: torch.Tensor, cfg: FinetuneConfig,
             loss_cfg: LossConfig, seed: int = 0) -> dict[str, float]:
    """Train `adapter` and `lam.fdm` in place on feature windows (N,T,P,D) with actions (N,T-1,A) in [-1,1].
    Returns the last step's unweighted rec and grid losses."""
    device = next(adapter.parameters()).device
    params = [*adapter.parameters(), *lam.fdm.parameters()]
    opt = AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    gen = torch.Generator().manual_seed(int(seed))
    lam.eval()  # no dropout in the fixed parts; the FDM is put in train mode below
    lam.fdm.train()
    adapter.train()
    last = {"rec_loss": float("nan"), "grid_loss": float("nan")}
    for _ in range(cfg.steps):
        idx = torch.randperm(len(feats), generator=gen)[:cfg.batch_size]
        f, a = feats[idx].to(device), actions[idx].to(device)
        with torch.no_grad():
            s = lam.states(f)
        ds_hat = lam.fdm(s[:, :-1], adapter(a))
        f_hat = lam.decoder(s[:, :-1] + ds_hat, f[:, 0])
        rec, grd = reconstruction(f_hat, f[:, 1:], loss_cfg.rec), grid(ds_hat, s[:, 1:] - s[:, :-1], loss_cfg.form)
        loss = loss_cfg.lambda_r * rec + loss_cfg.lambda_g * grd
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
        opt.step()
        last = {"rec_loss": float(rec.detach()), "grid_loss": float(grd.detach())}
    lam.eval()
    adapter.eval()
    return last
