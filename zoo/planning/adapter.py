"""The action adapter (paper App. B.9): a 2-layer SiLU MLP from real actions to the frozen IDM's latent actions."""
from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F
from torch import nn

from zoo.optim import SGD


@dataclasses.dataclass
class AdapterConfig:
    hidden: int = 256
    trajectories: int = 100  # training windows, one per episode (the paper: 100 trajectories, 3400 transitions)
    epochs: int = 3000
    lr: float = 0.01  # plain SGD, as in the paper
    batch_size: int = 10

    def __post_init__(self):
        for key in ("hidden", "trajectories", "epochs", "batch_size"):
            if getattr(self, key) < 1:
                raise ValueError(f"adapter.{key}={getattr(self, key)}: must be >= 1")


class ActionAdapter(nn.Module):
    """Real action (A) -> latent action (dz)."""

    def __init__(self, action_dim: int, latent_dim: int, hidden: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(action_dim, hidden), nn.SiLU(), nn.Linear(hidden, latent_dim))

    def forward(self, a: torch.Tensor) -> torch.Tensor:
        return self.net(a)


def fit_adapter(adapter: ActionAdapter, actions: torch.Tensor, latents: torch.Tensor, cfg: AdapterConfig,
                seed: int = 0) -> float:
    """Regress latents (M,dz) on actions (M,A) with SGD; returns the final MSE over all pairs."""
    gen = torch.Generator().manual_seed(int(seed))
    opt = SGD(adapter.parameters(), lr=cfg.lr)
    device = next(adapter.parameters()).device
    actions, latents = actions.to(device), latents.to(device)
    adapter.train()
    for _ in range(cfg.epochs):
        for idx in torch.randperm(len(actions), generator=gen).split(cfg.batch_size):
            loss = F.mse_loss(adapter(actions[idx]), latents[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        return float(F.mse_loss(adapter(actions), latents))
