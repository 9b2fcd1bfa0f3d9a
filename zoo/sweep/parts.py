"""A sweep's table assembled from its parts: runs of its file under other names (`zoo sweep FILE name=X "grid=..."`)
that together finished every grid point of the file.

A point comes from the part that finished it first, and only from a part that ran the file's base and the file's
definition of that point. A later part that finished the same point again does not replace it unless asked
(`zoo results --replace-finished`: then the newest is taken); either way the trials left out are listed, so a
selective rerun of the points one dislikes shows. The table is judged as if the file had run in one go only when it is that table: every
row's trials resolved to one config but the seed, and the parts ran the same code (one commit, or commits whose
Python is the same and whose YAML parses the same: comments may differ). Otherwise the problems say why not.
"""
from __future__ import annotations

import dataclasses
import subprocess
from pathlib import Path

import mlflow
import pandas as pd
import yaml

from registry import ConfigError, typed_config
from zoo.sweep.spec import SweepSpec, trials
from zoo.sweep.stored import SweepRuns

CODE = ["zoo", "components", "registry.py"]  # what a trial runs; docs and tests may differ between parts
COMMIT = "mlflow.source.git.commit"


@dataclasses.dataclass
class Assembled:
    sweep: SweepRuns        # the union of the points taken, under the file's spec and the newest part's parent
    used: list[SweepRuns]   # the parts that gave a point, newest first
    problems: list[str]     # why its claims cannot be judged; empty when they can
    superseded: list[str] = dataclasses.field(default_factory=list)  # one line per finished trial not taken

    def taken(self, part: SweepRuns) -> int:
        return int(self.sweep.runs["run_id"].isin(part.runs["run_id"]).sum())


def points(spec: dict) -> dict[str, list[str]]:
    """Trial name -> its overrides, for a spec as logged (sweep.json) or as dataclasses.asdict(load(FILE))."""
    return {t.name: t.overrides for t in trials(typed_config(SweepSpec, spec, "sweep"))}


def assemble(file_spec: dict, candidates: list[SweepRuns], replace_finished: bool = False) -> Assembled | None:
    """The file's table from `candidates` (its runs under any name, newest first); None when they do not finish
    every point of its grid between them, or the file is a search (its points are sampled, not named). A point
    finished by several parts is taken from the oldest, or with `replace_finished` from the newest."""
    if file_spec.get("search"):
        return None
    wanted = points(file_spec)
    taken: dict[str, tuple[SweepRuns, pd.Series]] = {}
    left: list[tuple[SweepRuns, pd.Series, SweepRuns]] = []  # (part, trial, the part whose trial was taken)
    order = candidates if replace_finished else candidates[::-1]  # the first to take a point keeps it
    for part in order:
        if part.spec.get("base") != file_spec["base"]:
            continue  # another recipe: its rows are an ablation of the file, not a part of it
        try:
            same = {n for n, o in points(part.spec).items() if wanted.get(n) == o}
        except ConfigError:  # logged by an older zoo whose spec no longer parses: its points cannot be compared
            continue
        for _, trial in part.runs[part.runs["status"] == "FINISHED"].iterrows():
            if trial["name"] in same and trial["name"] not in taken:
                taken[trial["name"]] = (part, trial)
            elif trial["name"] in same and taken[trial["name"]][1]["run_id"] != trial["run_id"]:
                left.append((part, trial, taken[trial["name"]][0]))
    if set(taken) != set(wanted):
        return None
    used = [p for p in candidates if any(p is part for part, _ in taken.values())]
    runs = pd.DataFrame([trial for _, trial in (taken[n] for n in wanted)]).reset_index(drop=True)
    sweep = SweepRuns(used[0].uri, used[0].parent, file_spec, runs)
    return Assembled(sweep, used, _row_problems(sweep) + _code_problems(used), superseded_lines(left, replace_finished))


def superseded_lines(left: list[tuple[SweepRuns, pd.Series, SweepRuns]], replace_finished: bool) -> list[str]:
    """One line per finished trial a point was not taken from, naming the part that gave the point instead."""
    if replace_finished:
        return [f"`{t['name']}` of `{p.name}` (run `{t['run_id']}`) replaced by the newer `{by.name}` "
                "(--replace-finished)" for p, t, by in left]
    return [f"`{t['name']}` of `{p.name}` (run `{t['run_id']}`) not taken: `{by.name}` finished that point first; "
            "`zoo results --replace-finished` takes the newest" for p, t, by in left]


def _row_problems(sweep: SweepRuns) -> list[str]:
    """Each row's trials must differ in their seed only, as the params every trial logs (its resolved config) say."""
    client = mlflow.MlflowClient(sweep.uri)
    params = {r: {k: v for k, v in client.get_run(r).data.params.items() if k != "seed"} for r in sweep.runs["run_id"]}
    out = []
    for row, group in sweep.runs.groupby("config", sort=False):
        configs = [params[r] for r in group["run_id"]]
        differ = sorted(k for k in set().union(*configs) if len({c.get(k) for c in configs}) > 1)
        if differ:
            out.append(f"row {row}'s trials resolved to different configs ({', '.join(differ[:5])}"
                       f"{' ...' if len(differ) > 5 else ''})")
    return out


def _code_problems(used: list[SweepRuns]) -> list[str]:
    commits = {p.name: p.parent.data.tags.get(COMMIT) for p in used}
    unknown = [n for n, c in commits.items() if not c]
    if unknown:
        return [f"part {', '.join(unknown)} logged no git commit, so its code cannot be compared with the others'"]
    newest = commits[used[0].name]
    out = []
    for name, commit in commits.items():
        if commit != newest and (changed := code_changes(commit, newest)):
            out.append(f"part {name} ran commit {commit[:12]}, whose code differs from {newest[:12]}'s: {changed}")
    return out


def code_changes(old: str, new: str, root: Path | None = None) -> str:
    """What differs in the code between two commits ('' when nothing a trial runs does): changed Python files, and
    YAML files that do not parse the same. Says so when git cannot tell."""
    root = root or Path(__file__).resolve().parents[2]

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, check=True).stdout

    def parsed(commit: str, path: str):
        try:
            return yaml.safe_load(git("show", f"{commit}:{path}"))
        except subprocess.CalledProcessError:
            return None  # added or deleted on one side

    try:
        files = git("diff", "--name-only", old, new, "--", *CODE).split()
    except (subprocess.CalledProcessError, OSError) as err:
        reason = (getattr(err, "stderr", "") or str(err)).strip().splitlines()
        return f"git cannot compare them here ({reason[0] if reason else 'no repository'})"
    changed = [f for f in files if f.endswith(".py")
               or f.endswith((".yaml", ".yml")) and parsed(old, f) != parsed(new, f)]
    return ", ".join(changed[:5]) + (" ..." if len(changed) > 5 else "")
