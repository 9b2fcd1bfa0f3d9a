"""Helpers shared by the metric modules: chunked iteration, device placement, figures as PNG bytes."""
from __future__ import annotations

import dataclasses
import io
from collections.abc import Iterator, Sequence

import numpy as np
import torch

DEFAULT_HORIZONS = (1, 4, 8, 15)


def model_device(module: torch.nn.Module) -> torch.device:
    """The device of a module's first parameter or buffer (CPU for a module with neither)."""
    for tensor in module.parameters():
        return tensor.device
    for tensor in module.buffers():
        return tensor.device
    return torch.device("cpu")


def chunks(n: int, size: int) -> Iterator[slice]:
    """Slices covering range(n) in pieces of at most `size`."""
    size = max(1, int(size))
    for start in range(0, n, size):
        yield slice(start, min(start + size, n))


def rollouts(lam, s_first: torch.Tensor, zs: Sequence[torch.Tensor]) -> list[torch.Tensor]:
    """`lam.rollout(s_first, z)` for each z of zs (each (B,T',dz)), as one batched rollout (the zs concatenated
    along the batch): predicted states (B,T',P,ds) per z."""
    s_hat = lam.rollout(s_first.repeat(len(zs), *[1] * (s_first.dim() - 1)), torch.cat(list(zs)))
    return list(s_hat.split(len(s_first)))


def state_mse(s_hat: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """Per-window, per-step MSE (N,T') of predicted states s_hat (N,T',P,ds) against the true s[:,1:] of s (N,T,...)."""
    return (s_hat - s[:, 1:]).pow(2).flatten(2).mean(-1)


@torch.no_grad()
def feature_errors(lam, f: torch.Tensor, s_hat: torch.Tensor) -> torch.Tensor:
    """Per-window, per-step feature MSE (N,T') of predicted states s_hat (N,T',P,ds) decoded against f[:,1:]."""
    f_hat = lam.decoder(s_hat, f[:, 0])
    return (f_hat - f[:, 1:]).pow(2).flatten(2).mean(-1)


def valid_horizons(horizons: Sequence[int], steps: int) -> tuple[list[int], list[int]]:
    """Split horizons into those a sequence of `steps` predicted steps can serve and those it cannot."""
    keep = [int(h) for h in horizons if 1 <= int(h) <= steps]
    skip = [int(h) for h in horizons if not 1 <= int(h) <= steps]
    return keep, skip


def to_numpy(x) -> np.ndarray:
    if torch.is_tensor(x):
        return x.detach().float().cpu().numpy() if x.is_floating_point() else x.detach().cpu().numpy()
    return np.asarray(x)


def new_figure(width: float, height: float):
    """A matplotlib Figure that never touches pyplot's global state (no display, Agg when saved)."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def figure_png(fig, dpi: int = 100) -> bytes:
    """Render a Figure to PNG bytes with the Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


@dataclasses.dataclass
class HorizonsConfig:
    """The rollout horizons h of a family's `@h` keys; those beyond the windows' T-1 are skipped with a note."""

    horizons: list[int] = dataclasses.field(default_factory=lambda: list(DEFAULT_HORIZONS))

    def __post_init__(self):
        if not self.horizons or min(self.horizons) < 1:
            raise ValueError(f"horizons={self.horizons}: list horizons >= 1, e.g. [1, 4, 8, 15]")


def skipped_note(keys: str, horizons: Sequence[int], steps: int) -> list[str]:
    _, skip = valid_horizons(horizons, steps)
    if not skip:
        return []
    return [f"{keys}@{', '.join(map(str, skip))}: not reported: the windows have only {steps} transitions"]
