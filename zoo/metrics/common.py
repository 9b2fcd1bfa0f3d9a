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
