"""Linear probe z -> true action (paper App. B.1; docs/design.md section 4 `probe/*`).

Protocol: the LAM is frozen; its latents on a held-out set with ground-truth actions are split 80/20 *by episode*
(overlapping stride-1 windows of one episode share transitions, so they must all land on the same side), z is
standardised with the training split's statistics, a linear map with bias is fitted, and the test MSE and R² are
reported as mean and std over the probe seeds. Actions must already be scaled to [-1, 1] (see `scale_to_unit`).

R² = 1 - MSE / Var, Var the variance of the test targets (mean over action dims): 0 is a constant predictor, 1 a
perfect one. `evaluate` reports it beside two references that give it meaning: the same model with a re-initialised
IDM (chance for this architecture) and the raw feature difference Δf (what the features hold; `delta_f_inputs`).

Two solvers:
- "closed_form" (default, fast): ridge least squares in float64 with a tiny ridge on the weights (not the bias).
- "sgd": the paper's optimiser, plain SGD lr 0.01, batch 32, `epochs` passes (5000 in the paper), MSE loss,
  weights initialised to zero so the result depends only on the seed's split and batch order.
Wide inputs (Δf) get `ridge="cv"`: the ridge picked on a held-out fifth of the training episodes.
"""
from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence

import numpy as np
import torch

from registry import METRICS
from zoo.analysis.chance import Chance
from zoo.metrics.common import to_numpy
from zoo.metrics.family import EvalInputs, FamilyResult, infer_latents
from zoo.optim import SGD

RIDGE_GRID = (1e-6, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)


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
        raise ValueError(f"the probe needs at least 2 episodes (or windows) to split, got {len(unique)}")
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


def _predict(x: np.ndarray, weights: np.ndarray) -> np.ndarray:
    return np.concatenate([x, np.ones((len(x), 1))], axis=1) @ weights


def pick_ridge(x: np.ndarray, y: np.ndarray, groups: np.ndarray, seed: int) -> float:
    """The ridge of RIDGE_GRID with the lowest MSE on a held-out fifth of the training groups."""
    if len(np.unique(groups)) < 2:  # one training episode: hold out windows instead
        groups = np.arange(len(groups))
    inner_train, inner_val = split_by_group(groups, 0.2, seed + 7919)
    errors = [((_predict(x[inner_val], fit_closed_form(x[inner_train], y[inner_train], r)) - y[inner_val]) ** 2)
              .mean() for r in RIDGE_GRID]
    return RIDGE_GRID[int(np.argmin(errors))]


def fit_sgd(x: np.ndarray, y: np.ndarray, seed: int, epochs: int = 5000, lr: float = 0.01,
            batch_size: int = 32) -> np.ndarray:
    """Weights (dz+1, A) of a linear layer trained with plain SGD on the MSE (the paper's probe optimiser)."""
    gen = torch.Generator().manual_seed(seed)
    xt = torch.as_tensor(x, dtype=torch.float32)
    yt = torch.as_tensor(y, dtype=torch.float32)
    w = torch.zeros(x.shape[1], y.shape[1], requires_grad=True)
    b = torch.zeros(y.shape[1], requires_grad=True)
    opt = SGD([w, b], lr=lr)
    for _ in range(epochs):
        order = torch.randperm(len(xt), generator=gen)
        for start in range(0, len(xt), batch_size):
            idx = order[start:start + batch_size]
            loss = ((xt[idx] @ w + b - yt[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return torch.cat([w.detach(), b.detach()[None]], 0).double().numpy()


@dataclasses.dataclass(frozen=True)
class Fit:
    """How a probe is fitted: closed-form ridge (`ridge`: its weight, or "cv" to pick it by grouped
    cross-validation), or SGD (`epochs`, `lr`, `batch_size`)."""

    method: str = "closed_form"
    ridge: float | str = 1e-6
    epochs: int = 5000
    lr: float = 0.01
    batch_size: int = 32


def probe_scores(z: np.ndarray, actions: np.ndarray, train: np.ndarray, test: np.ndarray, fit: Fit = Fit(),
                 seed: int = 0, groups: np.ndarray | None = None) -> tuple[float, float]:
    """(test MSE, test R²) of one probe fitted on the `train` mask (z standardised with train statistics).

    With `ridge="cv"` (wide inputs) the inputs are scaled by one overall std instead of per dimension: a Δf
    dimension that barely moves in the training episodes would otherwise be blown up on the test ones."""
    mean = z[train].mean(0)
    std = z[train].std(0) if fit.ridge != "cv" else np.full(z.shape[1], z[train].std())
    std = np.where(std > 1e-8, std, 1.0)  # a constant latent dimension carries nothing; leave it at zero
    x = (z - mean) / std
    if fit.method == "closed_form":
        ridge = pick_ridge(x[train], actions[train], groups[train], seed) if fit.ridge == "cv" else fit.ridge
        weights = fit_closed_form(x[train], actions[train], float(ridge))
    elif fit.method == "sgd":
        weights = fit_sgd(x[train], actions[train], seed, fit.epochs, fit.lr, fit.batch_size)
    else:
        raise ValueError(f"probe method '{fit.method}' is unknown: use closed_form or sgd")
    target = actions[test]
    mse = float(((_predict(x[test], weights) - target) ** 2).mean())
    var = float(target.var(0).mean())
    return mse, (1.0 - mse / var if var > 0 else float("nan"))


def linear_probe(z, actions, seeds: Sequence[int] = (0, 1, 2, 3), test_frac: float = 0.2, groups=None,
                 fit: Fit = Fit()) -> dict[str, float]:
    """Linear probe z (N,dz) -> actions (N,A) in [-1, 1]: probe/mse, probe/mse_std, probe/r2, probe/r2_std.

    `groups` (N,) gives each sample's episode (or window); the 80/20 split is drawn over groups (default: every
    sample is its own group). Each seed draws its own split (and batch order for "sgd"). The stds are population
    stds over the seeds (numpy's default, ddof=0).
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
        scores.append(probe_scores(z, actions, train, test, fit, seed, groups))
    mse, r2 = np.array(scores).T
    return {"probe/mse": float(mse.mean()), "probe/mse_std": float(mse.std()),
            "probe/r2": float(r2.mean()), "probe/r2_std": float(r2.std())}


def delta_f_inputs(feats: torch.Tensor, per_patch: int = 16, chunk: int = 64) -> np.ndarray:
    """The raw feature difference Δf_t = f_{t+1} - f_t of windows (N,T,P,D) as probe inputs (N*(T-1), P*k).

    Each patch's D dims are reduced to their top k = min(D, per_patch) principal directions (one basis shared by
    all patches, from these windows' Δf, no labels), so the probe stays a linear readout of Δf at any scale.
    Chunked over windows, so the paper scale (256 x 768 per frame) never holds a second copy of the features.
    """
    D = feats.shape[-1]
    k = min(per_patch, D)
    deltas = lambda part: (feats[part, 1:].float() - feats[part, :-1].float()).reshape(-1, D).double()
    parts = [slice(i, min(i + chunk, len(feats))) for i in range(0, len(feats), chunk)]
    total, count, second = torch.zeros(D, dtype=torch.float64), 0, torch.zeros(D, D, dtype=torch.float64)
    for part in parts:
        d = deltas(part)
        total, count, second = total + d.sum(0), count + len(d), second + d.T @ d
    mean = total / max(count, 1)
    _, vectors = torch.linalg.eigh(second / max(count, 1) - torch.outer(mean, mean))
    basis = vectors[:, -k:].flip(-1)  # (D,k), largest variance first
    steps, patches = feats.shape[1] - 1, feats.shape[2]
    return torch.cat([(deltas(part) @ basis).reshape(-1, steps, patches * k).flatten(0, 1)
                      for part in parts]).numpy()


@dataclasses.dataclass
class ProbeConfig:
    seeds: list[int] = dataclasses.field(default_factory=lambda: [0, 1, 2, 3])
    method: str = "closed_form"  # closed_form | sgd (the paper's optimiser)
    epochs: int = 5000  # sgd only

    def __post_init__(self):
        if self.method not in ("closed_form", "sgd"):
            raise ValueError(f"eval.probe.method='{self.method}': use closed_form or sgd")
        if not self.seeds:
            raise ValueError("eval.probe.seeds is empty: list at least one seed")


PROBE_MARGIN = 0.1  # an R² gap to the re-initialised IDM under 0.1 is within what seeds and probes move
PROBED = re.compile(r"^probe/(\w+/)?(mse|r2)$")


def probe_chance(key: str) -> Chance | None:
    """probe/mse and probe/r2 (and probe/<data>/...) are at chance when R² is no better than a re-initialised IDM's."""
    match = PROBED.match(key)
    if not match:
        return None
    prefix = f"probe/{match.group(1) or ''}"
    primary = Chance("probe/r2", "probe/r2_random_idm", 1.0, PROBE_MARGIN)  # the in-domain probe: has it learned?
    return Chance(f"{prefix}r2", f"{prefix}r2_random_idm", 1.0, PROBE_MARGIN, primary)


def probe_references(key: str) -> tuple[str, ...]:
    """Beside probe/r2: a re-initialised IDM's and raw Δf's R²; beside probe/mse: its R² too."""
    match = PROBED.match(key)
    if not match:
        return ()
    prefix = f"probe/{match.group(1) or ''}"
    refs = (f"{prefix}r2_random_idm", f"{prefix}r2_delta_f")
    return refs if match.group(2) == "r2" else (f"{prefix}r2", *refs)


@METRICS.register("probe", config=ProbeConfig, keys=("probe/*",), chance=probe_chance,
                  higher=("probe/*r2*", "val/probe_r2"),  # val/probe_r2: train.py's probe at each validation
                  references=probe_references, reference_keys=("probe/*_random_idm", "probe/*_delta_f"))
def probe_family(inputs: EvalInputs, cfg: ProbeConfig) -> FamilyResult:
    """Linear probe z -> true action (MSE, R²), beside a re-initialised IDM's R² and raw Δf's."""
    if inputs.actions_test is None:
        return FamilyResult(notes=["probe/mse: not reported: no ground-truth actions for the test windows"])
    z = inputs.latents()
    n, steps = z.shape[:2]
    actions = torch.as_tensor(np.asarray(inputs.actions_test, dtype=np.float64)).reshape(n * steps, -1)
    notes = []
    peak = float(actions.abs().max()) if actions.numel() else 0.0
    if peak > 1 + 1e-6:
        notes.append(f"probe/mse: actions reach |a| = {peak:.3g}, outside [-1, 1]: scale them "
                     "(zoo.metrics.probe.scale_to_unit) for the paper's protocol")
    episodes = np.arange(n) if inputs.episodes_test is None else np.asarray(inputs.episodes_test).reshape(-1)
    groups = np.repeat(episodes, steps)
    fit = Fit(method=cfg.method, epochs=cfg.epochs)
    try:
        values = linear_probe(z.flatten(0, 1), actions, cfg.seeds, groups=groups, fit=fit)
        z_random = infer_latents(inputs.lam.with_fresh_idm(), inputs.feats_test, inputs.chunk)
        values["probe/r2_random_idm"] = linear_probe(z_random.flatten(0, 1), actions, cfg.seeds, groups=groups,
                                                     fit=fit)["probe/r2"]
        values["probe/r2_delta_f"] = linear_probe(delta_f_inputs(inputs.feats_test), actions, cfg.seeds,
                                                  groups=groups, fit=Fit(ridge="cv"))["probe/r2"]
    except ValueError as err:
        return FamilyResult(notes=notes + [f"probe/mse: not reported: {err}"])
    return FamilyResult(values, notes=notes)
