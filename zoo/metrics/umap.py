"""A UMAP of the latent actions coloured by the true discrete action (paper App. B.3), as PNG bytes."""
from __future__ import annotations

import dataclasses

import matplotlib
import numpy as np

from registry import METRICS, require
from zoo.metrics.common import figure_png, new_figure, to_numpy
from zoo.metrics.family import EvalInputs, FamilyResult


def umap_embedding(z, n_neighbors: int = 15, min_dist: float = 0.1, seed: int = 0) -> np.ndarray:
    """2-D UMAP (umap-learn) of z (N,dz); raises ConfigError naming the extra when it is not installed."""
    umap = require("umap", "umap", "the UMAP figure (umap-learn)")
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
    samples (a seeded random subset) are embedded. Raises ConfigError when umap-learn is not installed.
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


@dataclasses.dataclass
class UmapConfig:
    max_points: int = 5000  # a seeded random subset of the test transitions is embedded


@METRICS.register("umap", config=UmapConfig)
def umap_family(inputs: EvalInputs, cfg: UmapConfig) -> FamilyResult:
    """umap.png: a 2-D UMAP of the test latents, coloured by the true discrete action."""
    if inputs.labels_test is None:
        return FamilyResult(notes=["umap.png: not drawn: no true discrete action labels for the test windows"])
    labels = np.asarray(inputs.labels_test).reshape(-1)
    try:
        png = umap_figure(inputs.latents().flatten(0, 1), labels, label_names=inputs.label_names,
                          max_points=cfg.max_points)
    except (ImportError, ValueError) as err:
        return FamilyResult(notes=[f"umap.png: not drawn: {err}"])
    return FamilyResult(figures={"umap.png": png})
