"""Linear probe z -> true action (paper App. B.1; DESIGN.md section 4 `probe/mse`).

Protocol: the LAM is frozen; its latents on a held-out set with ground-truth actions are split 80/20 *by window*
(every transition of a window lands on the same side, so the probe cannot memorise a window's neighbouring steps),
z is standardised with the training split's statistics, a linear map with bias is fitted, and the test MSE is
reported as mean and std over the probe seeds. Actions must already be scaled to [-1, 1] (see `scale_to_unit`).

Two solvers:
- "closed_form" (default, fast): ridge least squares in float64 with a tiny ridge on the weights (not the bias).
- "sgd": the paper's optimiser, plain SGD lr 0.01, batch 32, `epochs` passes (5000 in the paper), MSE loss,
  weights initialised to zero so the result depends only on the seed's split and batch order.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from zoo.metrics.common import to_numpy


def scale_to_unit(actions, low=None, high=None) -> np.ndarray:
    """Map actions to [-1, 1] per dimension with the given bounds (default: the data's own min and max)."""
    a = to_numpy(actions).astype(np.float64)
    flat = a.reshape(-1, a.shape[-1])
    low = flat.min(0) if low is None else np.asarray(low, dtype=np.float64)
    high = flat.max(0) if high is None else np.asarray(high, dtype=np.float64)
    span = np.where(high - low > 0, high - low, 1.0)
    return 2.0 * (a - low) / span - 1.0


def split_by_group(groups: np.ndarray, test_frac: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Boolean train and test masks over samples: a random `test_frac` of the distinct groups go to test."""
    unique = np.unique(groups)
    if len(unique) < 2:
        raise ValueError(f"the probe needs at least 2 windows to split, got {len(unique)}")
    n_test = min(len(unique) - 1, max(1, round(test_frac * len(unique))))
    test_groups = np.random.default_rng(seed).permutation(unique)[:n_test]
    test = np.isin(groups, test_groups)
    return ~test, test


def fit_closed_form(x: np.ndarray, y: np.ndarray, ridge: float = 1e-6) -> np.ndarray:
    """Weights (dz+1, A) of y ~ [x, 1] @ W by ridge least squares; `ridge` is scaled by the sample count."""
    xb = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    reg = ridge * len(x) * np.eye(xb.shape[1])
    reg[-1, -1] = 0.0  # never shrink the bias
    return np.linalg.solve(xb.T @ xb + reg, xb.T @ y)


def fit_sgd(x: np.ndarray, y: np.ndarray, seed: int, epochs: int = 5000, lr: float = 0.01,
            batch_size: int = 32) -> np.ndarray:
    """Weights (dz+1, A) of a linear layer trained with plain SGD on the MSE (the paper's probe optimiser)."""
    gen = torch.Generator().manual_seed(seed)
    xt = torch.as_tensor(x, dtype=torch.float32)
    yt = torch.as_tensor(y, dtype=torch.float32)
    w = torch.zeros(x.shape[1], y.shape[1], requires_grad=True)
    b = torch.zeros(y.shape[1], requires_grad=True)
    opt = torch.optim.SGD([w, b], lr=lr)
    for _ in range(epochs):
        order = torch.randperm(len(xt), generator=gen)
        for start in range(0, len(xt), batch_size):
            idx = order[start:start + batch_size]
            loss = ((xt[idx] @ w + b - yt[idx]) ** 2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    return torch.cat([w.detach(), b.detach()[None]], 0).double().numpy()


def probe_mse(z: np.ndarray, actions: np.ndarray, train: np.ndarray, test: np.ndarray, method: str = "closed_form",
              seed: int = 0, ridge: float = 1e-6, epochs: int = 5000, lr: float = 0.01, batch_size: int = 32) -> float:
    """Test MSE of one probe fitted on the `train` mask (z standardised with train statistics)."""
    mean = z[train].mean(0)
    std = z[train].std(0)
    std = np.where(std > 1e-8, std, 1.0)  # a constant latent dimension carries nothing; leave it at zero
    x = (z - mean) / std
    if method == "closed_form":
        weights = fit_closed_form(x[train], actions[train], ridge)
    elif method == "sgd":
        weights = fit_sgd(x[train], actions[train], seed, epochs, lr, batch_size)
    else:
        raise ValueError(f"probe method '{method}' is unknown: use closed_form or sgd")
    pred = np.concatenate([x[test], np.ones((int(test.sum()), 1))], axis=1) @ weights
    return float(((pred - actions[test]) ** 2).mean())


def linear_probe(z, actions, seeds: Sequence[int] = (0, 1, 2, 3), test_frac: float = 0.2, groups=None,
                 method: str = "closed_form", ridge: float = 1e-6, epochs: int = 5000, lr: float = 0.01,
                 batch_size: int = 32) -> dict[str, float]:
    """Linear probe z (N,dz) -> actions (N,A) in [-1, 1]: {"probe/mse": mean, "probe/mse_std": std} over seeds.

    `groups` (N,) gives each sample's window; the 80/20 split is drawn over windows (default: every sample is its
    own window). Each seed draws its own split (and batch order for "sgd"). The std is the population std over the
    seeds (numpy's default, ddof=0).
    """
    z = to_numpy(z).astype(np.float64).reshape(len(z), -1)
    actions = to_numpy(actions).astype(np.float64)
    actions = actions.reshape(len(actions), -1)
    if len(z) != len(actions):
        raise ValueError(f"probe: {len(z)} latents but {len(actions)} actions")
    groups = np.arange(len(z)) if groups is None else to_numpy(groups).reshape(-1)
    if len(groups) != len(z):
        raise ValueError(f"probe: {len(groups)} group ids for {len(z)} samples")
    scores = []
    for seed in seeds:
        train, test = split_by_group(groups, test_frac, seed)
        scores.append(probe_mse(z, actions, train, test, method, seed, ridge, epochs, lr, batch_size))
    return {"probe/mse": float(np.mean(scores)), "probe/mse_std": float(np.std(scores))}
