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
import hashlib
import json
import subprocess
import tempfile
from pathlib import Path

import mlflow
import pandas as pd
import yaml
from mlflow.exceptions import MlflowException

from registry import ConfigError, typed_config
from zoo.store.runs import run_reference
from zoo.store.sweeps import SweepRuns
from zoo.store.tags import Tag, tag_filter
from zoo.sweep.spec import SweepSpec, trials

CODE = ["zoo", "components", "registry.py"]  # what a trial runs; docs and tests may differ between parts
COMMIT = "mlflow.source.git.commit"
CODE_FILE = "code.json"  # on a parent `zoo export` wrote: its code as this check compares it, for clones without it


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
    stores = {trial["run_id"]: part.uri for part, trial in taken.values()}  # parts may come from different stores
    problems = _row_problems(sweep, stores) + _code_problems(used)
    return Assembled(sweep, used, problems, superseded_lines(left, replace_finished))


def superseded_lines(left: list[tuple[SweepRuns, pd.Series, SweepRuns]], replace_finished: bool) -> list[str]:
    """One line per finished trial a point was not taken from, naming the part that gave the point instead."""
    if replace_finished:
        return [f"`{t['name']}` of `{p.name}` (run `{t['run_id']}`) replaced by the newer `{by.name}` "
                "(--replace-finished)" for p, t, by in left]
    return [f"`{t['name']}` of `{p.name}` (run `{t['run_id']}`) not taken: `{by.name}` finished that point first; "
            "`zoo results --replace-finished` takes the newest" for p, t, by in left]


def _row_problems(sweep: SweepRuns, stores: dict[str, str]) -> list[str]:
    """Each row's trials must differ in their seed only, as the params every trial logs (its resolved config) say."""
    pretrain_keys: dict[str, str | None] = {}
    params = {r: _recipe(r, stores[r], pretrain_keys) for r in sweep.runs["run_id"]}
    out = []
    for row, group in sweep.runs.groupby("config", sort=False):
        configs = [params[r] for r in group["run_id"]]
        differ = sorted(k for k in set().union(*configs) if len({c.get(k) for c in configs}) > 1)
        if differ:
            out.append(f"row {row}'s trials resolved to different configs ({', '.join(differ[:5])}"
                       f"{' ...' if len(differ) > 5 else ''})")
    return out


def _recipe(run_id: str, uri: str, pretrain_keys: dict[str, str | None]) -> dict[str, str]:
    """A trial's logged params but its seed. A pretrained start counts as its pretrain's config key, not its run id:
    parts run in different stores each train the same pretrain once (sweeps/*.yaml `pretrain`). `pretrain_keys`
    holds the keys looked up so far, as a table's trials share their pretrain."""
    client = mlflow.MlflowClient(uri)
    params = {k: v for k, v in client.get_run(run_id).data.params.items() if k != "seed"}
    start = run_reference(params.get("train.init_from", ""))
    if start and start not in pretrain_keys:
        pretrain = _run_or_import(client, start)
        pretrain_keys[start] = pretrain.data.tags.get(Tag.PRETRAIN_KEY) if pretrain else None  # else by its run id
    if start and pretrain_keys[start]:
        params["train.init_from"] = f"the pretrain {pretrain_keys[start]}"
    return params


def _run_or_import(client, run_id: str):
    """The run `run_id` names: this store's, or its import from the record (which logs it under a new id and keeps
    the old one as a tag, while the trials' params still name the old one); None when the store has neither."""
    try:
        return client.get_run(run_id)
    except MlflowException:
        experiments = [e.experiment_id for e in client.search_experiments()]
        found = client.search_runs(experiments, tag_filter({Tag.SOURCE_RUN: run_id}), max_results=1)
        return found[0] if found else None


def _code_problems(used: list[SweepRuns]) -> list[str]:
    commits = {p.name: p.parent.data.tags.get(COMMIT) for p in used}
    unknown = [n for n, c in commits.items() if not c]
    if unknown:
        return [f"part {', '.join(unknown)} logged no git commit, so its code cannot be compared with the others'"]
    newest = commits[used[0].name]
    out = []
    for part in used:
        commit = commits[part.name]
        if commit != newest and (changed := _changes(part, commit, used[0], newest)):
            out.append(f"part {part.name} ran commit {commit[:12]}, whose code differs from {newest[:12]}'s: {changed}")
    return out


def _changes(old_part: SweepRuns, old: str, new_part: SweepRuns, new: str) -> str:
    """code_changes, from the parts' exported code.json where this clone's git lacks one of the commits."""
    if not (_has_commit(old) and _has_commit(new)):
        logged_old, logged_new = logged_code(old_part, old), logged_code(new_part, new)
        if logged_old is not None and logged_new is not None:
            return fingerprint_changes(logged_old, logged_new)
    return code_changes(old, new)


def _has_commit(commit: str, root: Path | None = None) -> bool:
    root = root or Path(__file__).resolve().parents[2]
    try:
        return subprocess.run(["git", "-C", str(root), "cat-file", "-e", f"{commit}^{{commit}}"],
                              capture_output=True, check=False).returncode == 0
    except OSError:
        return False


def logged_code(part: SweepRuns, commit: str) -> dict[str, str] | None:
    """The code.json a part's parent carries, when it is of that commit."""
    from mlflow.exceptions import MlflowException

    with tempfile.TemporaryDirectory() as tmp:
        try:
            logged = json.loads(Path(mlflow.MlflowClient(part.uri).download_artifacts(
                part.parent_id, CODE_FILE, tmp)).read_text())
        except (MlflowException, OSError, ValueError):
            return None
    return logged.get("files") if isinstance(logged, dict) and logged.get("commit") == commit else None


def code_fingerprint(commit: str, root: Path | None = None) -> dict[str, str] | None:
    """Each code file at `commit` as code_changes compares it: a Python file by its blob hash, a YAML file by a hash
    of its parsed content; None when git does not have the commit."""
    root = root or Path(__file__).resolve().parents[2]

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, check=True).stdout

    try:
        listing = git("ls-tree", "-r", commit, "--", *CODE)
    except (subprocess.CalledProcessError, OSError):
        return None
    out = {}
    for line in listing.splitlines():
        meta, path = line.split("\t", 1)
        blob = meta.split()[2]
        if path.endswith(".py"):
            out[path] = blob
        elif path.endswith((".yaml", ".yml")):
            try:
                parsed = json.dumps(yaml.safe_load(git("cat-file", "blob", blob)), sort_keys=True, default=str)
            except yaml.YAMLError:
                parsed = blob  # unparsable: compared as text
            out[path] = hashlib.sha256(parsed.encode()).hexdigest()
    return out


def fingerprint_changes(old: dict[str, str], new: dict[str, str]) -> str:
    """code_changes' answer from two code_fingerprint maps: the files that differ, added or deleted ones too."""
    changed = sorted(p for p in old.keys() | new.keys() if old.get(p) != new.get(p))
    return ", ".join(changed[:5]) + (" ..." if len(changed) > 5 else "")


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
