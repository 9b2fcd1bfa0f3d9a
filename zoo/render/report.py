"""`zoo report SWEEP`: one self-contained HTML page (figures inlined as PNG) of a sweep, logged to its parent run.

Sections: the ablation table (the paper's column beside ours); the paper's claims with their verdicts; the
reconstruction-action mismatch (rank correlations across trials between `val/rec_loss` and each action metric, with
scatter plots and a plain verdict); the validation curves of paper Fig. 1; utilization against horizon; the
singular-value spectra; the attention heatmaps.
"""
from __future__ import annotations

import base64
import html
import re
import tempfile
import time
from pathlib import Path

import pandas as pd
from mlflow.exceptions import MlflowException

from zoo.analysis.mismatch import REC, RULE, conclusion
from zoo.metrics.common import figure_png, new_figure
from zoo.render.table import claims_table, sweep_table, title
from zoo.store.sweeps import SweepRuns
from zoo.store.tags import Role, Tag, tag_filter

CURVES = ("val/rec_loss", "val/grid_loss", "val/action_loss")


# ------------------------------------------------------------------------------------------------------------ figures
def _colours(configs) -> dict[str, object]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return {c: cmap(i % 10) for i, c in enumerate(dict.fromkeys(configs))}


def scatter_figure(runs: pd.DataFrame, metrics: list[str], table: pd.DataFrame, per_row: int = 4) -> bytes:
    cols, rows = min(per_row, len(metrics)), -(-len(metrics) // per_row)
    fig = new_figure(3.3 * cols, 3.0 * rows)
    colours = _colours(runs["config"])
    for i, metric in enumerate(metrics):
        ax = fig.add_subplot(rows, cols, i + 1)
        for config, group in runs.groupby("config", sort=False):
            ax.scatter(group[REC], group[metric], color=colours[config], label=config, s=22)
        row = table[table["metric"] == metric].iloc[0]
        ax.set_title(f"{metric}\nalignment {row.alignment:+.2f} [{row.low:+.2f}, {row.high:+.2f}]", fontsize=9)
        ax.set_xlabel(REC)
        ax.grid(alpha=0.3)
    fig.axes[0].legend(fontsize=7)
    return figure_png(fig)


def curves_figure(histories: dict[str, dict[str, list[tuple[int, float]]]], runs: pd.DataFrame) -> bytes:
    """Paper Fig. 1: reconstruction, grid and action losses against step, one line per trial, a colour per model."""
    fig = new_figure(11, 3.2)
    colours = _colours(runs["config"])
    for i, key in enumerate(CURVES):
        ax = fig.add_subplot(1, len(CURVES), i + 1)
        for _, r in runs.iterrows():
            points = histories.get(r.run_id, {}).get(key)
            if points:
                steps, values = zip(*points)
                first = not any(line.get_label() == r.config for line in ax.lines)
                ax.plot(steps, values, color=colours[r.config], label=r.config if first else "_", lw=1.2)
        ax.set_title(key)
        ax.set_xlabel("step")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    fig.axes[0].legend(fontsize=7)
    return figure_png(fig)


def utilization_figure(runs: pd.DataFrame) -> bytes | None:
    """Paper's utilization figure: U(h) against horizon h, mean ± std over seeds per configuration."""
    keys = sorted((c for c in runs.columns if re.fullmatch(r"util/U_\d+", c)), key=lambda c: int(c.split("_")[-1]))
    if not keys:
        return None
    horizons = [int(k.split("_")[-1]) for k in keys]
    fig = new_figure(5.5, 3.6)
    ax = fig.add_subplot()
    for config, group in runs.groupby("config", sort=False):
        ax.errorbar(horizons, group[keys].mean(), yerr=group[keys].std(ddof=1).fillna(0), marker="o", capsize=3,
                    label=config)
    ax.axhline(0, color="grey", lw=0.8)
    ax.set_xlabel("horizon h (autoregressive steps)")
    ax.set_ylabel("U(h) %")
    ax.set_xticks(horizons)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return figure_png(fig)


# ------------------------------------------------------------------------------------------------------------ reading
def _histories(client, runs: pd.DataFrame) -> dict[str, dict[str, list[tuple[int, float]]]]:
    return {r: {k: sorted((m.step, m.value) for m in client.get_metric_history(r, k)) for k in CURVES}
            for r in runs["run_id"]}


def _child_figures(client, sweep: SweepRuns, name: str) -> dict[str, bytes]:
    """One logged figure (figures/<name>) per configuration, from its first seed that has it; when no trial logged
    it, the sweep's pretrain stage's (its IDM is shared by every trial)."""
    pretrain = client.search_runs([sweep.parent.info.experiment_id],
                                  tag_filter({Tag.PARENT: sweep.parent_id, Tag.ROLE: Role.PRETRAIN}))
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for stage in (zip(sweep.runs["config"], sweep.runs["run_id"]),
                      (("pretrain stage (shared by every trial)", r.info.run_id) for r in pretrain)):
            for config, run_id in stage:
                if config in out:
                    continue
                try:
                    path = client.download_artifacts(run_id, f"figures/{name}", tmp)
                except (MlflowException, OSError):  # this run did not log the figure
                    continue
                out[config] = Path(path).read_bytes()
                Path(path).unlink()
            if out:
                return out
    return out


# ------------------------------------------------------------------------------------------------------------- HTML
def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'


def _section(anchor: str, heading: str, body: str) -> str:
    return f'<section id="{anchor}"><h2>{html.escape(heading)}</h2>{body}</section>'


def _missing(what: str, fix: str) -> str:
    return f'<p class="missing">No trial of this sweep logged {html.escape(what)}. {html.escape(fix)}</p>'


def _mismatch_html(table: pd.DataFrame, runs: pd.DataFrame) -> str:
    if not len(table):
        return _missing(f"{REC} together with an action metric (probe, util, planning) on 3+ trials",
                        "Add them to eval.metrics and run more trials.")
    cols = ["metric", "n", "presets", "alignment", "low", "high", "verdict", "reason"]
    shown = table[cols].to_html(index=False, float_format=lambda v: f"{v:+.3f}", classes="mismatch", border=0)
    return (f'<p class="verdict"><b>{html.escape(conclusion(table))}</b></p>'
            f"<p>Each point is one trial (final values). {html.escape(RULE)}</p>"
            f"{shown}{_img(scatter_figure(runs, list(table['metric']), table), 'mismatch scatter plots')}")


def _figures_html(figures: dict[str, bytes], what: str) -> str:
    return "".join(f"<figure>{_img(png, f'{what} {config}')}<figcaption>{html.escape(config)}</figcaption></figure>"
                   for config, png in figures.items())


STYLE = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0}td,th{padding:.3em .7em;border-bottom:1px solid #ddd;text-align:right}
td:first-child,th:first-child,td:last-child{text-align:left}img{max-width:100%}figure{display:inline-block;margin:.5em}
.missing{color:#a60}.verdict{font-size:1.1em}code{background:#f4f4f4;padding:0 .2em}"""


def build(sweep: SweepRuns, client, table: pd.DataFrame) -> str:
    """The page; `table` is `zoo.analysis.mismatch.mismatch(sweep.runs, FACTS)`."""
    runs = sweep.runs
    parent = sweep.parent
    curves = _histories(client, runs)
    util = utilization_figure(runs)
    spectra = _child_figures(client, sweep, "spectrum.png")
    attention = _child_figures(client, sweep, "attention.png")
    has_curves = any(points for h in curves.values() for points in h.values())
    finished = (runs["status"] == "FINISHED").sum()
    started = time.strftime("%Y-%m-%d %H:%M", time.localtime(parent.info.start_time / 1000))
    sections = [
        _section("table", f"Table: {title(sweep)}",
                 f"<p>Mean ± std over seeds; best per column in bold; ↑/↓: higher/lower is better.</p>"
                 f"{sweep_table(sweep, 'html')}"),
        _section("claims", "The paper's claims", claims_table(sweep, "html") or
                 '<p class="missing">This sweep states no claims: add report.claims to its file, e.g. '
                 "<code>at &gt; adaln on util/U@15</code>.</p>"),
        _section("mismatch", "Reconstruction-action mismatch", _mismatch_html(table, runs)),
        _section("curves", "Validation curves (paper Fig. 1)",
                 _img(curves_figure(curves, runs), "validation curves") if has_curves else
                 _missing("validation losses", "Set train.val_every below train.steps.")),
        _section("utilization", "Utilization against horizon",
                 _img(util, "utilization against horizon") if util else
                 _missing("util/U@h", "Add util to eval.metrics.")),
        _section("spectra", "Singular-value spectra of the latent actions",
                 _figures_html(spectra, "spectrum") if spectra else
                 _missing("spectrum figures", "Add spectrum to eval.metrics.")),
        _section("attention", "Attention heatmaps (AQ-IDM action queries over patches)",
                 _figures_html(attention, "attention") if attention else
                 _missing("attention heatmaps", "Add attention to eval.metrics (AQ-IDM only).")),
    ]
    head = (f"<h1>Sweep {html.escape(sweep.name)}</h1><p>{html.escape(sweep.spec.get('description') or '')}</p>"
            f"<p>Parent run <code>{sweep.origin_id}</code> in <code>{html.escape(sweep.uri)}</code>, started "
            f"{started}; {finished} of {len(runs)} trials finished.</p>")
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>LAM Zoo: {html.escape(sweep.name)}'
            f"</title><style>{STYLE}</style></head><body>{head}{''.join(sections)}</body></html>")
