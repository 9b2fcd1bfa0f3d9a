"""`zoo results`: RESULTS.md from the MLflow store, one section per sweep that states the paper's numbers or claims.

Each section reads the newest run of its sweep: the table with the paper's column, the claims with their verdicts
(zoo.analysis.claims), the rank correlations of the reconstruction-action mismatch, and what it takes to reproduce it. A sweep
with no run yet is listed with the command that runs it. Runs of a sweep's file under another name (`zoo sweep FILE
name=other ...`: some rows, one factor changed) follow its section with their own tables, newest first, so a part
of a table measured on its own is shown where the table is. When no run of the file finished every grid point but its
runs under any name did between them, the section is the table assembled from them (zoo.sweep.parts). Runs come
from the project's record (`results/`) and the store together, a run in both once (zoo.record.sources). A copy is
logged to the store as a `zoo.role=results` run.
"""
from __future__ import annotations

import dataclasses
import shlex
import time

import mlflow

from registry import ConfigError
from zoo.analysis.claims import FAILS, HOLDS, INCONCLUSIVE, NOT_TESTED, TEST, VERDICTS, judge_report
from zoo.analysis.mismatch import REC, RULE, conclusion, mismatch
from zoo.metrics import FACTS
from zoo.record.sources import Sources
from zoo.render.table import format_claims, sweep_table
from zoo.store.runs import SESSION_METRIC
from zoo.store.sweeps import SweepRuns
from zoo.store.tags import Tag
from zoo.sweep.parts import Assembled, assemble, points
from zoo.sweep.spec import read, spec_hash, sweep_names
from zoo.sweep.stored import open_sweep


def paper_sweeps() -> list[str]:
    """The sweep files whose report names the paper's numbers or claims."""
    out = []
    for name in sweep_names():
        spec = read(name)
        if spec.report.paper is not None or spec.report.claims:
            out.append(name)
    return out


def _tag(sweep: SweepRuns, key: str) -> str | None:
    """A parent tag, else the first trial's (sweeps logged before parents carried it)."""
    if key in sweep.parent.data.tags:
        return sweep.parent.data.tags[key]
    client = mlflow.MlflowClient(sweep.uri)
    for run_id in sweep.runs["run_id"]:
        value = client.get_run(run_id).data.tags.get(key)
        if value:
            return value
    return None


def _minutes(ms: int) -> str:
    return f"{ms / 60000:.1f} min"


def run_facts(sweep: SweepRuns, name: str, spec) -> list[str]:
    """`spec`: the sweep file as it is now (read(name)), to tell whether it changed since the run."""
    info = sweep.parent.info
    finished = int((sweep.runs["status"] == "FINISHED").sum())
    wall = _minutes(info.end_time - info.start_time) if info.end_time else "still running"
    sessions = mlflow.MlflowClient(sweep.uri).get_metric_history(sweep.parent_id, SESSION_METRIC)
    if len(sessions) > 1:  # resumed: the time it ran, not the pauses between
        wall = f"{sum(m.value for m in sessions):.1f} min in {len(sessions)} sessions"
    commit = _tag(sweep, "mlflow.source.git.commit") or "unknown"
    base = sweep.spec.get("base") or {}
    done = sweep.runs[sweep.runs["status"] == "FINISHED"]
    seeds = done.groupby("config").size() if len(done) else None
    facts = [
        f"Reproduce: `{sweep.parent.data.tags.get(Tag.COMMAND, f'zoo sweep {name}')}`",
        (f"Run: parent `{sweep.origin_id}`, {info.status.lower()}, {finished} of {len(sweep.runs)} trials finished, "
        f"started {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(info.start_time / 1000))}, wall time {wall}"),
        f"Commit `{commit[:12]}`, scale `{base.get('scale', '?')}`, data `{base.get('data', '?')}`, "
        + (f"finished seeds per row: {seeds.min()}" + (f"–{seeds.max()}" if seeds.max() != seeds.min() else "")
           if seeds is not None else "no finished trials"),
    ]
    if sweep.parent.data.tags.get(Tag.ERROR):
        facts.append(f"Not complete: {sweep.parent.data.tags[Tag.ERROR]}")
    now = spec_hash(_as_run(sweep, spec))
    logged = sweep.parent.data.tags.get(Tag.SPEC_HASH)
    if logged and logged != now:
        facts.append(f"The sweep file changed after this run (spec hash {logged} then, {now} now): the run's own "
                     f"spec is its parent's `sweep.json`; rerun to measure the file as it is")
    return facts


def _as_run(sweep: SweepRuns, spec):
    """The sweep file as it is now with the run's own command-line overrides (a cut grid is not a changed file)."""
    parts = shlex.split(sweep.parent.data.tags.get(Tag.COMMAND, ""))
    if len(parts) > 3 and parts[:2] == ["zoo", "sweep"]:
        try:
            return read(parts[2], parts[3:])
        except ConfigError:  # the file moved, or its keys no longer take these overrides: compare the file alone
            pass
    return spec


def correlations(sweep: SweepRuns) -> str:
    """The mismatch across trials, when the table has val/rec_loss and an action metric."""
    named = sweep.report.get("metrics") or []
    if REC not in named:
        return ""
    table = mismatch(sweep.runs, FACTS, named)
    if not len(table):
        return ""
    lines = [(f"Reconstruction against action quality across {int(table['n'].max())} trials, between the presets' "
              "means (the rule is stated at the top)."), "",
             "| metric | n | presets | alignment of means | one-sided 95 % bounds | verdict |", "|---|---|---|---|---|---|"]
    lines += [f"| {r.metric} | {r.n} | {r.presets} | {r.alignment:+.2f} | [{r.low:+.2f}, {r.high:+.2f}] | "
              f"{r.reason} |" for r in table.itertuples()]
    return "\n".join(lines + ["", f"**{conclusion(table)}**"])


def deviations_text(deviations: list[dict]) -> str:
    """The sweep's declared departures from the paper's protocol, each with its reason."""
    if not deviations:
        return "Deviations from the paper's protocol: none declared."
    lines = [("Deviations from the paper's protocol (chosen for the table as a whole, before its verdict; a "
              "verdict below holds under this recipe):")]
    return "\n".join(lines + [f"- {d.get('what', '?')}: {d.get('reason', '?')}" for d in deviations])


@dataclasses.dataclass
class Section:
    name: str
    text: str
    counts: dict[str, int]  # verdict -> claims
    ran: bool
    parts: bool = False  # runs of its file under other names are shown
    sweeps: list[SweepRuns] = dataclasses.field(default_factory=list)  # the runs it reports


def renamed_runs(name: str, sources: Sources) -> list[SweepRuns]:
    """The newest run of each other sweep name made from this file (its command `zoo sweep NAME name=...`), newest
    first, each with at least one finished trial."""
    newest: dict[str, tuple[str, object]] = {}
    for uri, parent in sources.parents(None):  # newest first
        parts = shlex.split(parent.data.tags.get(Tag.COMMAND, ""))
        stored = parent.data.tags.get(Tag.SWEEP)
        if parts[:3] == ["zoo", "sweep", name] and stored not in (None, name) and stored not in newest:
            newest[stored] = (uri, parent)
    sweeps = [open_sweep(p.info.run_id, uri) for uri, p in newest.values()]
    return [s for s in sweeps if (s.runs["status"] == "FINISHED").any()]


def renamed_section(sweep: SweepRuns, file: str, spec) -> str:
    facts = "\n".join(f"- {f}" for f in run_facts(sweep, file, spec))
    description = sweep.spec.get("description") or ""
    return "\n\n".join(p for p in [f"### {file}, run as `{sweep.name}`", description, facts, sweep_table(sweep, "md")] if p)


def section(name: str, sources: Sources, replace_finished: bool = False) -> Section:
    spec = read(name)
    renamed = renamed_runs(name, sources)
    sweep = sources.newest(name)  # None: never run in the store or the record
    built, file_spec = None, dataclasses.asdict(spec)
    if sweep is None or not set(points(file_spec)) <= set(_finished(sweep)):
        candidates = sorted(renamed + ([sweep] if sweep else []), key=lambda s: s.parent.info.start_time, reverse=True)
        built = assemble(file_spec, candidates, replace_finished)
    shown = [s for s in renamed if not built or not any(s is u for u in built.used)]
    parts_run = "\n\n".join(renamed_section(s, name, spec) for s in shown)
    if built:
        return dataclasses.replace(assembled_section(name, spec, built, parts_run), sweeps=[*built.used, *shown])
    if sweep is None:
        text = (f'<a id="{name}"></a>\n\n## {name}\n\n{spec.description}\n\nNot in the record or the store yet: '
                f'`zoo sweep {name}`.' + (f" Parts of it were, under other names:\n\n{parts_run}" if parts_run else "")
                + "\n")
        return Section(name, text, {}, False, bool(parts_run), shown)
    verdicts = judge_report(sweep.report, sweep.runs, FACTS)
    facts = "\n".join(f"- {f}" for f in run_facts(sweep, name, spec))
    return dataclasses.replace(_section(name, spec, sweep, facts, verdicts, parts_run), sweeps=[sweep, *shown])


def _finished(sweep: SweepRuns) -> list[str]:
    return list(sweep.runs.loc[sweep.runs["status"] == "FINISHED", "name"])


def assembled_section(name: str, spec, built: Assembled, parts_run: str) -> Section:
    """The file's table from its parts, judged only when it is the table one run of the file would give."""
    n = len(built.used)
    lines = [(f"Assembled from {n} part{'s' if n > 1 else ''}, as no run of the whole file in this store finished "
              f"every grid point (in one go: `zoo sweep {name}`); each point from the newest part that finished it:")]
    for part in built.used:
        taken = built.taken(part)
        lines.append(f"- `{part.name}`, {taken} trial{'s' if taken > 1 else ''} taken: "
                     + "; ".join(run_facts(part, name, spec)))
    if built.superseded:
        lines.append("\nFinished trials not taken (a finished point is not replaced by a later part unless asked):")
        lines += [f"- {s}" for s in built.superseded]
    if built.problems:
        claims = len(built.sweep.report.get("claims") or [])
        lines.append(f"\n**Claims not judged** ({claims} not tested): " + "; ".join(built.problems))
        verdicts, counts = [], {**dict.fromkeys(VERDICTS, 0), NOT_TESTED: claims}
    else:
        lines.append("\nJudged as one run: every row's trials resolved to one config but the seed (their logged "
                     "params), and the parts ran the same code (their commits differ in no Python and in no YAML "
                     "as parsed)")
        verdicts, counts = judge_report(built.sweep.report, built.sweep.runs, FACTS), None
    return _section(name, spec, built.sweep, "\n".join(lines), verdicts, parts_run, counts)


def _section(name: str, spec, sweep: SweepRuns, facts: str, verdicts: list, parts_run: str,
             counts: dict[str, int] | None = None) -> Section:
    counts = counts or {v: sum(x.verdict == v for x in verdicts) for v in VERDICTS}
    paper = sweep.report.get("paper") or {}
    table = sweep.report.get("table")
    parts = [f'<a id="{name}"></a>\n\n## {name}' + (f": {table}" if table else ""), spec.description, facts]
    if sweep.report.get("note"):
        parts.append(f"Setting: {sweep.report['note']}")
    parts.append(deviations_text(sweep.report.get("deviations") or []))
    if paper.get("source"):
        parts.append(f"Paper column: {paper['source']}.")
    parts.append(sweep_table(sweep, "md") if len(sweep.runs) else "No trial has logged yet.")
    if verdicts:  # the test is stated once, at the top
        parts.append(format_claims(verdicts, "md", bool(sweep.report.get("deviations"))).rsplit("\n\n", 1)[0])
    if corr := correlations(sweep):
        parts.append(corr)
    if parts_run:
        parts.append(f"Parts of this sweep run under other names:\n\n{parts_run}")
    return Section(name, "\n\n".join(p for p in parts if p) + "\n", counts, True, bool(parts_run))


def provenance(sections: list[Section], sources: Sources) -> str:
    """Where the page's runs come from, and the newest one's end: the same text on every machine holding them."""
    reported = [s for sec in sections for s in sec.sweeps]
    labels = [sources.label(u) for u in sources.uris if any(s.uri == u for s in reported)]
    labels = labels or [sources.label(u) for u in sources.uris]
    ends = [s.parent.info.end_time or s.parent.info.start_time for s in reported]
    newest = f", whose newest run ended {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(max(ends) / 1000))}" \
        if ends else ""
    return " and ".join(labels) + newest


def page(sections: list[Section], sources: Sources) -> str:
    rows = ["| sweep | claims | holds | does not hold | inconclusive | not tested |", "|---|---|---|---|---|---|"]
    for s in sections:
        if s.ran:
            rows.append(f"| [{s.name}](#{s.name}) | {sum(s.counts.values())} | {s.counts[HOLDS]} | "
                        f"{s.counts[FAILS]} | {s.counts[INCONCLUSIVE]} | {s.counts[NOT_TESTED]} |")
        else:
            shown = f"; [parts of it](#{s.name}) were" if s.parts else ""
            rows.append(f"| {s.name} | not in the record or the store yet: `zoo sweep {s.name}`{shown} | | | | |")
    head = [
        "# Results: the paper's claims, measured",
        (f"Written by `zoo results` from {provenance(sections, sources)}; each section is the newest run of its sweep, or its table assembled from runs of parts of it "
        "(the section says which). Every number is ours (mean ± sample std over seeds) "
        "unless its column says paper; the paper's numbers come from its own datasets and scale, so compare "
        "orderings, not values."),
        ("**Recipes.** Each sweep runs the paper's protocol unless its section lists a deviation, each with its "
         "reason; a recipe is chosen for a table as a whole, before the table's verdict is seen, and a verdict under "
         "a deviated recipe says \"under this recipe\". The sweep file's `report.deviations` declares them."),
        f"**Verdicts.** {TEST}",
        f"**Mismatch.** {RULE}",
        "\n".join(rows),
    ]
    return "\n\n".join(head) + "\n\n" + "\n".join(s.text for s in sections)
