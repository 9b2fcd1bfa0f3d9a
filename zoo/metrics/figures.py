"""Figures: AQ-IDM's action-to-patch attention (paper App. B.4) and a UMAP of the latents (App. B.3).

Both return PNG bytes, rendered with matplotlib's Agg canvas without touching pyplot.
"""
from __future__ import annotations

import matplotlib
import numpy as np

from zoo.metrics.common import figure_png, new_figure, to_numpy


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


def umap_embedding(z, n_neighbors: int = 15, min_dist: float = 0.1, seed: int = 0) -> np.ndarray:
    """2-D UMAP (umap-learn) of z (N,dz); raises ImportError naming the package when it is not installed."""
    try:
        import umap
    except ImportError as err:
        raise ImportError("the UMAP figure needs umap-learn: pip install umap-learn "
                          f"(import failed: {err})") from None
    z = to_numpy(z).astype(np.float32).reshape(len(z), -1)
    kwargs = {"n_neighbors": max(2, min(n_neighbors, len(z) - 1)), "min_dist": min_dist, "random_state": seed,
              "n_jobs": 1}
    try:
        reducer = umap.UMAP(compatibility_layout=True, **kwargs)  # umap-learn >= 0.6: keep 0.5's layout
    except TypeError:
        reducer = umap.UMAP(**kwargs)
    return reducer.fit_transform(z)


def umap_figure(z, labels, label_names=None, n_neighbors: int = 15, min_dist: float = 0.1, seed: int = 0,
                max_points: int | None = 5000, title: str = "Latent actions (UMAP)") -> bytes:
    """PNG of a 2-D UMAP of z (N,dz) coloured by the true discrete action labels (N,).

    `label_names` maps a label to its name for the legend (a dict or a list indexed by label). At most `max_points`
    samples (a seeded random subset) are embedded. Raises ImportError when umap-learn is not installed.
    """
    z = to_numpy(z).reshape(len(z), -1)
    labels = to_numpy(labels).reshape(-1)
    if len(labels) != len(z):
        raise ValueError(f"umap_figure: {len(z)} latents but {len(labels)} labels")
    if len(z) < 4:
        raise ValueError(f"umap_figure: UMAP needs at least 4 samples, got {len(z)}")
    if max_points is not None and len(z) > max_points:
        keep = np.random.default_rng(seed).choice(len(z), max_points, replace=False)
        z, labels = z[keep], labels[keep]
    emb = umap_embedding(z, n_neighbors, min_dist, seed)
    fig = new_figure(5.0, 4.4)
    ax = fig.add_subplot()
    classes = np.unique(labels)
    cmap = matplotlib.colormaps["tab10" if len(classes) <= 10 else "tab20"]
    for i, c in enumerate(classes):
        sel = labels == c
        name = label_names[c] if label_names is not None else str(c)
        ax.scatter(emb[sel, 0], emb[sel, 1], s=6, alpha=0.7, label=name, color=cmap(i % cmap.N))
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title)
    if len(classes) <= 20:
        ax.legend(title="true action", fontsize=7, markerscale=2, loc="best")
    return figure_png(fig)
