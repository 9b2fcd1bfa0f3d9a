"""`zoo table SWEEP`: a sweep's ablation table from MLflow, trials grouped by configuration over seeds.

Rows are the sweep's configurations (its grid keys other than seed, or `report.rows`), columns its `report.metrics`
(the paper table the sweep names). Cells are mean ± sample std over seeds, the best mean per column in bold.
"""
from __future__ import annotations

import html
import io

import numpy as np
import pandas as pd

from registry import ConfigError, typed_config
from zoo.analysis.claims import FAILS, HOLDS, TEST, Verdict, judge_report, row_names
from zoo.analysis.summary import best_rows, pareto_front, summarise
from zoo.metrics import FACTS, higher_is_better, is_reference, references
from zoo.store.keys import metric_key
from zoo.store.names import trial_params
from zoo.store.sweeps import SweepRuns, child_runs
from zoo.store.tags import Role, Tag
from zoo.store.uri import check_server, require_store, resolve_uri
from zoo.sweep.spec import Search

FORMATS = {"md": ".md", "latex": ".tex", "csv": ".csv", "html": ".html"}


def with_references(metrics: list[str], logged) -> list[str]:
    """`metrics` with each one's logged reference columns after it (the metric registry names them: chance, a
    re-initialised IDM, random actions; the ceiling, raw Δf, the Simulator). Reference columns are never bold."""
    out = []
    for m in metrics:
        out += [m, *(r for r in references(m) if r not in metrics and metric_key(r) in logged)]
    return list(dict.fromkeys(out))


def row_header(rows: list[str]) -> tuple[str, list[str]]:
    """Paper layout: when every row varies the same keys, the header names them and cells hold only values."""
    params = [trial_params(r) for r in rows]
    keys = list(params[0]) if params else []
    if keys and all(list(p) == keys for p in params):
        return ", ".join(keys), [", ".join(p.values()) for p in params]
    return "config", rows


def number(v: float, digits: int = 3, scale: float | None = None) -> str:
    """Fixed decimals, or thousands separators from 1e4 (parameter counts); `scale`: the value whose format to use."""
    return f"{v:,.0f}" if abs(v if scale is None else scale) >= 1e4 else f"{v:.{digits}f}"


def paper_column(paper: dict[str, dict[str, float]] | None, rows: list[str], metric: str) -> dict[str, float] | None:
    """The paper's value of `metric` per table row, when the sweep's report.paper gives any."""
    found = {r: v for r in rows for m, v in (paper or {}).get(r, {}).items() if metric_key(m) == metric_key(metric)}
    return found or None


def format_table(summary: pd.DataFrame, fmt: str = "md", digits: int = 3,
                 paper: dict[str, dict[str, float]] | None = None) -> str:
    """`paper`: the paper's numbers by row label and metric; each metric that has some gets a column beside ours."""
    if fmt not in FORMATS:
        raise ConfigError(f"--format {fmt}: choose from {', '.join(FORMATS)}")
    metrics = list(dict.fromkeys(summary.columns.get_level_values(0)))
    rows = list(summary.index)
    best = best_rows(summary, higher_is_better, is_reference)
    papers = {m: col for m in metrics if (col := paper_column(paper, rows, m))}
    header, labels = row_header(rows)
    if fmt == "csv":
        flat = summary.copy()
        # `metric:stat`: `_std` would clash with logged keys of that name (probe/mse_std, a spread over probe seeds)
        flat.columns = [f"{m}:{stat}" for m, stat in flat.columns]
        for m, col in papers.items():
            flat.insert(flat.columns.get_loc(f"{m}:n") + 1, f"{m}:paper", [col.get(r, np.nan) for r in rows])
        flat.insert(0, "best", [" ".join(m for m in metrics if r in best.get(m, ())) for r in rows])
        flat.index = labels
        return flat.to_csv(index_label=header)

    def cell(row, m):
        mean, std = summary.loc[row, (m, "mean")], summary.loc[row, (m, "std")]
        if pd.isna(mean):
            return "–"
        text = number(mean, digits) + ("" if pd.isna(std) else f" ± {number(std, digits, mean)}")
        bold = row in best.get(m, ())
        if fmt == "latex":
            text = text.replace("±", r"\pm").replace(",", "{,}")
            return f"$\\mathbf{{{text}}}$" if bold else f"${text}$"
        if fmt == "html":
            return f"<b>{text}</b>" if bold else text
        return f"**{text}**" if bold else text

    def paper_cell(row, m):
        v = papers[m].get(row)
        return "–" if v is None else f"{v:,.0f}" if abs(v) >= 1e4 else f"{v:g}"  # as the paper prints it

    columns = []
    for m in metrics:
        columns += [(m, cell)] + ([(m, paper_cell)] if m in papers else [])
    heads = [f"{m} (paper)" if fn is paper_cell else f"{m} (ref)" if is_reference(m)
             else f"{m} {'↑' if higher_is_better(m) else '↓'}" for m, fn in columns]
    body = [[label, *(fn(r, m) for m, fn in columns)] for r, label in zip(rows, labels)]
    if fmt == "latex":
        def tex(s):
            return s.replace("_", r"\_").replace("↑", r"$\uparrow$").replace("↓", r"$\downarrow$")

        lines = [r"\begin{tabular}{l" + "c" * len(columns) + "}", r"\toprule",
                 " & ".join(tex(h) for h in [header, *heads]) + r" \\", r"\midrule"]
        lines += [" & ".join([tex(b[0]), *b[1:]]) + r" \\" for b in body]
        return "\n".join(lines + [r"\bottomrule", r"\end{tabular}"])
    if fmt == "html":
        head = "".join(f"<th>{html.escape(h)}</th>" for h in [header, *heads])
        trs = "".join("<tr>" + "".join(f"<td>{c if i else html.escape(c)}</td>" for i, c in enumerate(b)) + "</tr>"
                      for b in body)
        return f"<table><thead><tr>{head}</tr></thead><tbody>{trs}</tbody></table>"
    lines = ["| " + " | ".join([header, *heads]) + " |", "|---|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(b) + " |" for b in body]
    return "\n".join(lines)


def paper_rows(sweep: SweepRuns) -> dict[str, dict[str, float]]:
    """The sweep's report.paper values keyed by table row label."""
    paper = sweep.report.get("paper") or {}
    names = row_names(list(dict.fromkeys(sweep.runs["config"])))
    return {names.get(r, r): values for r, values in (paper.get("values") or {}).items()}


UNDER_RECIPE = "under this recipe"


def shown_verdict(verdict: str, deviated: bool) -> str:
    """A decision reached under a recipe that departs from the paper's says so."""
    return f"{verdict} {UNDER_RECIPE}" if deviated and verdict in (HOLDS, FAILS) else verdict


def format_claims(verdicts: list[Verdict], fmt: str = "md", deviated: bool = False) -> str:
    """The claims with their verdicts and statistics (md or html); '' without claims. `deviated`: the sweep declares
    departures from the paper's protocol (report.deviations), so a decision is "under this recipe"."""
    if not verdicts:
        return ""
    rows = [(v.claim.text, shown_verdict(v.verdict, deviated), v.statistic() if v.pairs else v.reason)
            for v in verdicts]
    if fmt == "html":
        trs = "".join(f'<tr><td>{html.escape(c)}</td><td class="{v.removesuffix(" " + UNDER_RECIPE).replace(" ", "-")}">'
                      f'<b>{html.escape(v)}</b></td>'
                      f"<td>{html.escape(s)}</td></tr>" for c, v, s in rows)
        return (f"<table><thead><tr><th>claim</th><th>verdict</th><th>statistic</th></tr></thead><tbody>{trs}"
                f"</tbody></table><p>{html.escape(TEST)}</p>")
    lines = ["| claim | verdict | statistic |", "|---|---|---|"]
    lines += [f"| {c} | **{v}** | {s} |" for c, v, s in rows]
    return "\n".join(lines) + f"\n\n{TEST}"


def claims_table(sweep: SweepRuns, fmt: str = "md") -> str:
    return format_claims(judge_report(sweep.report, sweep.runs, FACTS), fmt, bool(sweep.report.get("deviations")))


def table_metrics(sweep: SweepRuns, metrics: list[str] | None = None) -> list[str]:
    """--metrics, else the sweep's report.metrics, else every metric its trials logged but training and system use."""
    return list(metrics or sweep.report.get("metrics") or
                sorted(c for c in sweep.runs.columns if "/" in c and not c.startswith(("train/", "system/"))))


def title(sweep: SweepRuns) -> str:
    table = sweep.report.get("table")
    return sweep.name + (f" ({table})" if table else "")


def sweep_table(sweep: SweepRuns, fmt: str = "md", metrics: list[str] | None = None) -> str:
    if sweep.runs.empty:
        raise ConfigError(f"sweep '{sweep.name}' (parent run {sweep.parent_id}) has no trial runs yet")
    objectives = search_objectives(sweep)
    wanted = table_metrics(sweep, metrics)
    wanted += [m for m, _ in objectives if m not in wanted] if len(objectives) > 1 else []
    summary = summarise(sweep.runs, with_references(wanted, sweep.runs))
    text = format_table(summary, fmt, paper=paper_rows(sweep))
    if len(objectives) < 2:
        return text
    front = pareto_front(summary, objectives)
    if fmt == "csv":  # a column, so the front can be filtered on
        table = pd.read_csv(io.StringIO(text))
        table.insert(1, "pareto", [row in front for row in summary.index])
        return table.to_csv(index=False)
    on = ", ".join(f"{m} ({mode})" for m, mode in objectives)
    note = f"Pareto front on {on}: {'; '.join(front) or 'none'} (no other row is at least as good on every one)."
    if fmt == "latex":
        return f"{text}\n% {note}"
    return f"{text}\n\n" + (f"<p>{html.escape(note)}</p>" if fmt == "html" else note)


def search_objectives(sweep: SweepRuns) -> list[tuple[str, str]]:
    """A search sweep's objectives as logged: [(metric, min|max)], [] for a grid."""
    search = sweep.spec.get("search")
    return typed_config(Search, search, "sweep.search").objectives if search else []


def parent_table(client, parent_id: str, spec, fmt: str = "md") -> tuple[str, str]:
    """The table `zoo sweep` prints when it ends (and logs to the parent run): -> (its title, its text)."""
    import dataclasses

    runs = child_runs(client, parent_id, spec.report.rows or None)
    sweep = SweepRuns(client.tracking_uri, client.get_run(parent_id), dataclasses.asdict(spec), runs)
    text = sweep_table(sweep, fmt)
    if fmt == "md" and (claims := claims_table(sweep)):
        text += f"\n\n{claims}"
    return title(sweep), text


def stored_runs(targets: list[str], tracking_uri: str | None) -> pd.DataFrame:
    """Runs named by id (`zoo train` runs, trials, anything with metrics), one row each, as `child_runs` gives a
    sweep's: a run's row is its name, with its id's start when two runs share a name."""
    import mlflow
    from mlflow.exceptions import MlflowException

    from zoo.store.runs import run_reference

    uri = resolve_uri(tracking_uri)
    check_server(uri)
    require_store(uri)
    client = mlflow.MlflowClient(tracking_uri=uri)
    rows = []
    for target in targets:
        run_id = run_reference(target)
        if run_id is None:
            raise ConfigError(f"zoo table {' '.join(targets)}: '{target}' is not a run id; compare runs by id "
                              "(runs:/<id> or 32-hex, as zoo train prints), or give one sweep")
        try:
            run = client.get_run(run_id)
        except MlflowException:
            raise ConfigError(f"run {run_id} is not in {uri}; pass --tracking-uri for another store") from None
        rows.append({"run_id": run_id, "name": run.data.tags.get("mlflow.runName", run_id), **run.data.metrics})
    df = pd.DataFrame(rows)
    twice = df["name"].duplicated(keep=False)
    df.insert(2, "config", [f"{n} ({r[:8]})" if t else n for n, r, t in zip(df["name"], df["run_id"], twice)])
    return df


def runs_table(targets: list[str], fmt: str, metrics: list[str] | None, tracking_uri: str | None) -> str:
    """`zoo table RUN_ID RUN_ID ...`: runs side by side, one row each, the metrics they logged as columns."""
    runs = stored_runs(targets, tracking_uri)
    wanted = list(metrics or sorted(c for c in runs.columns if "/" in c and not c.startswith(("train/", "system/"))
                                    and not is_reference(c)))
    return format_table(summarise(runs, with_references(wanted, runs)), fmt)


def is_sweep(target: str, tracking_uri: str | None) -> bool:
    """A name, a file, or the id of a sweep's parent run (a run id of anything else is a run to compare)."""
    import mlflow
    from mlflow.exceptions import MlflowException

    from zoo.store.runs import RUN_ID

    if not RUN_ID.match(target):
        return True
    try:
        run = mlflow.MlflowClient(tracking_uri=resolve_uri(tracking_uri)).get_run(RUN_ID.match(target).group(2))
    except MlflowException:
        return True  # open_sweep says it is not in the store
    return run.data.tags.get(Tag.ROLE) == Role.PARENT
