"""AQ-IDM's action-to-patch attention heatmap (paper App. B.4), as PNG bytes (matplotlib's Agg canvas, no pyplot)."""
from __future__ import annotations

import dataclasses

import numpy as np
import torch

from registry import METRICS
from zoo.metrics.common import figure_png, new_figure, to_numpy
from zoo.metrics.family import EvalInputs, FamilyResult


def attention_heatmap(attn, grid: int, frames=None, mode: str = "both", title: str | None = None) -> bytes:
    """PNG of action-to-patch attention A (T',M,P) of one window, P = grid*grid row-major patches.

    One column per transition t -> t+1. mode "mean": one row, the attention averaged over the M queries;
    "queries": one row per query q_1..q_M; "both" (default): the mean row then one row per query. Each row shares
    one colour scale from its smallest to its largest weight (the maps are softmaxes over patches: uniform attention
    is 1/P, stated in the title). With `frames` (T,3,H,W)
    uint8 or float in [0,1], a top row shows frame t+1 and the maps are overlaid on it, upsampled to the image.
    """
    a = to_numpy(attn).astype(np.float64)
    if a.ndim == 4 and a.shape[0] == 1:
        a = a[0]
    if a.ndim != 3 or a.shape[-1] != grid * grid:
        raise ValueError(f"attention_heatmap: expected (T',M,{grid * grid}) attention, got {a.shape}")
    steps, queries = a.shape[:2]
    maps = a.reshape(steps, queries, grid, grid)
    rows = {"mean": [("mean", maps.mean(1))],
            "queries": [(f"q{m + 1}", maps[:, m]) for m in range(queries)]}
    if mode == "both":
        rows = rows["mean"] + (rows["queries"] if queries > 1 else [])
    elif mode in rows:
        rows = rows[mode]
    else:
        raise ValueError(f"attention_heatmap: mode '{mode}' is unknown: use mean, queries or both")
    images = None
    if frames is not None:
        images = to_numpy(frames)
        images = images.astype(np.float64) / (255.0 if images.dtype == np.uint8 else 1.0)
        images = np.clip(images.transpose(0, 2, 3, 1), 0, 1)[1:steps + 1]  # frame t+1 ends transition t
    n_rows = len(rows) + (images is not None)
    fig = new_figure(1.3 * steps + 0.8, 1.3 * n_rows + 0.5)
    axes = np.asarray(fig.subplots(n_rows, steps, squeeze=False))
    if images is not None:
        for t in range(steps):
            axes[0, t].imshow(images[t])
        axes[0, 0].set_ylabel("frame", fontsize=8)
    offset = int(images is not None)
    for r, (name, row) in enumerate(rows):
        vmin, vmax = float(row.min()), float(row.max())
        vmax = vmax if vmax > vmin else vmin + 1e-9
        for t in range(steps):
            ax = axes[r + offset, t]
            if images is not None:
                h, w = images.shape[1:3]
                ax.imshow(images[t])
                im = ax.imshow(row[t], cmap="inferno", vmin=vmin, vmax=vmax, alpha=0.6, extent=(0, w, h, 0),
                               interpolation="bilinear")
            else:
                im = ax.imshow(row[t], cmap="inferno", vmin=vmin, vmax=vmax, interpolation="nearest")
        axes[r + offset, 0].set_ylabel(name, fontsize=8)
        fig.colorbar(im, ax=list(axes[r + offset]), shrink=0.8, pad=0.01)
    for t in range(steps):
        axes[0, t].set_title(f"t={t}\u2192{t + 1}", fontsize=8)
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title or f"Action-to-patch attention (AQ-IDM); uniform = 1/P = {1 / (grid * grid):.3g}", fontsize=10)
    return figure_png(fig)


@dataclasses.dataclass
class AttentionConfig:
    mode: str = "both"  # mean | queries | both

    def __post_init__(self):
        if self.mode not in ("mean", "queries", "both"):
            raise ValueError(f"eval.attention.mode='{self.mode}': use mean, queries or both")


@METRICS.register("attention", config=AttentionConfig)
def attention_family(inputs: EvalInputs, cfg: AttentionConfig) -> FamilyResult:
    """attention.png: where AQ-IDM's action queries look, on the first test window."""
    lam = inputs.lam
    attn_fn = getattr(lam.idm, "attention", None)
    if not callable(attn_fn):
        return FamilyResult(notes=[(f"attention.png: not drawn: the IDM ({type(lam.idm).__name__}) has no "
                                   "attention(s_prev, s_next) method (only AQ-IDM's action queries attend to "
                                   "patches)")])
    with torch.no_grad():
        s = lam.states(inputs.feats_test[:1].to(inputs.device).float())
        attn = attn_fn(s[:, :-1], s[:, 1:])[0].cpu()  # (T',M,P)
    background = inputs.frames_test[0] if inputs.frames_test is not None else None
    return FamilyResult(figures={"attention.png": attention_heatmap(attn, lam.dims.grid, frames=background,
                                                                    mode=cfg.mode)})
