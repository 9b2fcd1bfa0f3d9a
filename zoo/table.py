"""Ablation tables from MLflow: a sweep's child runs grouped by configuration over seeds, mean ± std, best bold."""
from __future__ import annotations

import re

import pandas as pd

from zoo.tracking import metric_key

HIGHER_IS_BETTER = ("util/U_", "spectrum/rankme", "eff/frames_per_s", "planning/success", "planning/coverage")


def higher_is_better(metric: str) -> bool:
    return metric.startswith(HIGHER_IS_BETTER)


def child_runs(client, parent_id: str) -> pd.DataFrame:
    """One row per trial run: its name, status and latest metric values."""
    parent = client.get_run(parent_id)
    runs = client.search_runs([parent.info.experiment_id], f"tags.`mlflow.parentRunId` = '{parent_id}'",
                              max_results=5000)
    runs = sorted(runs, key=lambda r: r.info.start_time)  # rows in the order the sweep ran them
    rows = [{"run_id": r.info.run_id, "name": r.data.tags.get("mlflow.runName", r.info.run_id),
             "role": r.data.tags.get("zoo.role", "trial"), "status": r.info.status, **r.data.metrics} for r in runs]
    df = pd.DataFrame(rows)
    return df[df["role"] == "trial"] if len(df) else df


def row_label(name: str) -> str:
    """A trial's configuration without its seed: 'fdm=at seed=1' -> 'fdm=at'."""
    return re.sub(r"\s*\bseed=\S+", "", name).strip() or "(base)"


def summarise(runs: pd.DataFrame, metrics: list[str]) -> pd.DataFrame:
    """Mean and std over seeds per configuration; columns (metric, 'mean'|'std'|'n')."""
    runs = runs.assign(row=runs["name"].map(row_label))
    present = [metric_key(m) for m in metrics if metric_key(m) in runs]
    grouped = runs.groupby("row", sort=False)[present]
    out = pd.concat({"mean": grouped.mean(), "std": grouped.std(ddof=0), "n": grouped.count()}, axis=1)
    return out.swaplevel(axis=1).sort_index(axis=1, level=0, sort_remaining=False)[present]


def format_table(summary: pd.DataFrame, fmt: str = "md", digits: int = 3) -> str:
    metrics = list(dict.fromkeys(summary.columns.get_level_values(0)))
    best = {}
    for m in metrics:
        means = summary[(m, "mean")]
        if means.notna().any():
            best[m] = means.idxmax() if higher_is_better(m) else means.idxmin()

    def cell(row, m):
        mean, std = summary.loc[row, (m, "mean")], summary.loc[row, (m, "std")]
        if pd.isna(mean):
            return "–"
        text = f"{mean:.{digits}f} ± {0.0 if pd.isna(std) else std:.{digits}f}"
        if fmt == "latex":
            text = text.replace("±", r"\pm")
            return f"$\\mathbf{{{text}}}$" if best.get(m) == row else f"${text}$"
        return f"**{text}**" if best.get(m) == row and fmt == "md" else text

    rows = list(summary.index)
    if fmt == "csv":
        flat = summary.copy()
        flat.columns = [f"{m}_{stat}" for m, stat in flat.columns]
        flat.insert(0, "best", [",".join(m for m in metrics if best.get(m) == r) for r in rows])
        return flat.to_csv(index_label="config")
    arrows = [f"{m} {'↑' if higher_is_better(m) else '↓'}" for m in metrics]
    if fmt == "latex":
        arrows = [a.replace("↑", r"$\uparrow$").replace("↓", r"$\downarrow$").replace("_", r"\_") for a in arrows]
        lines = [r"\begin{tabular}{l" + "c" * len(metrics) + "}", r"\toprule",
                 " & ".join(["config", *arrows]) + r" \\", r"\midrule"]
        lines += [" & ".join([r.replace("_", r"\_"), *(cell(r, m) for m in metrics)]) + r" \\" for r in rows]
        return "\n".join(lines + [r"\bottomrule", r"\end{tabular}"])
    lines = ["| config | " + " | ".join(arrows) + " |", "|---|" + "---|" * len(metrics)]
    lines += ["| " + " | ".join([r, *(cell(r, m) for m in metrics)]) + " |" for r in rows]
    return "\n".join(lines)


def print_table(client, parent_id: str, spec, fmt: str = "md") -> str:
    runs = child_runs(client, parent_id)
    metrics = spec.report.metrics or sorted(c for c in runs.columns if "/" in c and not c.startswith("train/"))
    text = format_table(summarise(runs, metrics), fmt)
    title = f"{spec.name}" + (f" ({spec.report.table})" if spec.report.table else "")
    print(f"\n{title}\n{text}\n")
    client.log_text(parent_id, text, f"tables/{spec.name}.{fmt}")
    return text
