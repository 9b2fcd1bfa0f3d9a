"""MPPI (Williams et al., ICRA 2016) in torch, vectorised over samples: sample action sequences around a mean,
weight them by exp(-cost / temperature), move the mean to the weighted average, execute its first action.

    planner = MPPI(MPPIConfig(), action_dim=2)
    for step in range(15):
        plan = planner.plan(cost_fn)     # cost_fn: actions (N,H,A) in [-1,1] -> cost (N,)
        env.step(plan[0])
        planner.advance()                # warm start: shift the plan by one step
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable

import torch


@dataclasses.dataclass
class MPPIConfig:
    context: int = 2  # past frames the world model sees (paper App. B.9)
    horizon: int = 10
    samples: int = 200
    temperature: float = 0.05  # on costs rescaled to [0, 1] per round, so it is independent of the cost's units
    iterations: int = 1  # optimisation rounds per executed step (the paper: a single one)
    noise_std: float = 0.5  # sampling std in action units (actions live in [-1, 1])
    noise_beta: float = 0.5  # correlated noise: e_t = beta e_{t-1} + (1 - beta) w_t, smooth sequences (0 = white)
    warm_start: bool = True  # start each step from the previous plan shifted by one
    replan_every: int = 1  # execute this many planned actions before planning again

    def __post_init__(self):
        for key in ("context", "horizon", "samples", "iterations", "replan_every"):
            if getattr(self, key) < 1:
                raise ValueError(f"mppi.{key}={getattr(self, key)}: must be >= 1")
        if self.replan_every > self.horizon:
            raise ValueError(f"mppi.replan_every={self.replan_every} exceeds mppi.horizon={self.horizon}")
        if self.temperature <= 0 or self.noise_std <= 0:
            raise ValueError("mppi.temperature and mppi.noise_std must be > 0")
        if not 0 <= self.noise_beta < 1:
            raise ValueError(f"mppi.noise_beta={self.noise_beta}: use 0 <= beta < 1")


class MPPI:
    """Sampling-based MPC over action sequences (H, A) bounded to [low, high]."""

    def __init__(self, cfg: MPPIConfig, action_dim: int, low: float = -1.0, high: float = 1.0,
                 seed: int = 0, device: torch.device | str = "cpu"):
        self.cfg, self.action_dim, self.low, self.high = cfg, action_dim, low, high
        self.device = torch.device(device)
        self.gen = torch.Generator(device=self.device).manual_seed(int(seed))
        self.reset()

    def reset(self) -> None:
        self.mean = torch.zeros(self.cfg.horizon, self.action_dim, device=self.device)

    def noise(self) -> torch.Tensor:
        """(N,H,A) low-pass filtered Gaussian noise, rescaled so each step's std is noise_std."""
        c = self.cfg
        white = torch.randn(c.samples, c.horizon, self.action_dim, generator=self.gen, device=self.device)
        out, prev = torch.empty_like(white), torch.zeros_like(white[:, 0])
        for t in range(c.horizon):
            prev = c.noise_beta * prev + (1 - c.noise_beta) * white[:, t]
            out[:, t] = prev
        # the filter shrinks the variance by (1-b)/(1+b) in the stationary limit; undo it
        scale = ((1 + c.noise_beta) / (1 - c.noise_beta)) ** 0.5
        return out * scale * c.noise_std

    @torch.no_grad()
    def plan(self, cost_fn: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
        """The optimised mean sequence (H, A); the executed action is its first row."""
        for _ in range(self.cfg.iterations):
            actions = (self.mean + self.noise()).clamp(self.low, self.high)
            actions[0] = self.mean  # the incumbent is always a candidate
            cost = cost_fn(actions).to(self.device, torch.float32)
            span = (cost.max() - cost.min()).clamp(min=1e-12)
            weights = torch.softmax(-(cost - cost.min()) / span / self.cfg.temperature, dim=0)
            self.mean = (weights[:, None, None] * actions).sum(0)
        return self.mean.clone()

    def advance(self, steps: int = 1) -> None:
        """After executing `steps` actions: shift the plan (warm start) or start from zero again."""
        if self.cfg.warm_start:
            self.mean = torch.cat([self.mean[steps:], self.mean[-1:].expand(steps, -1)])
        else:
            self.reset()
