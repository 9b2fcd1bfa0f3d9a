"""The sweep file: schema, validation with one-line errors, and expansion into trials."""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import itertools
import json
import sys
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from registry import ConfigError, closest, typed_config
from zoo import SHIPPED_SWEEPS
from zoo.config import RunConfig, build_lam, composed, finish, load_config
from zoo.store.names import grid_name, row_label, value_text


@dataclasses.dataclass
class Base:
    preset: str = "act_lam"
    scale: str = "cpu"
    data: str = "shapes"
    overrides: list[str] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class Pretrain:
    """Trained once, cached by its resolved config's hash; every trial takes and freezes `freeze` from it."""

    overrides: list[str] = dataclasses.field(default_factory=list)
    freeze: list[str] = dataclasses.field(default_factory=lambda: ["adapter", "idm"])

    def __post_init__(self):
        from components.lam import PARTS

        for part in self.freeze:
            if part not in PARTS:
                raise ConfigError(f"sweep.pretrain.freeze: unknown part '{part}' (parts: {', '.join(PARTS)})")


@dataclasses.dataclass
class Param:
    type: str = "uniform"  # uniform | loguniform | int | logint | choice
    low: float | None = None
    high: float | None = None  # inclusive for int and logint
    values: list[Any] | None = None
    q: float | None = None  # quantise uniform and int to multiples of q

    def check(self, key: str) -> None:
        """What Ray or Optuna would reject with a traceback once the search starts."""
        where = f"sweep.search.space.{key}"
        if self.type not in PARAM_TYPES:
            raise ConfigError(f"{where}.type='{self.type}': {closest(self.type, PARAM_TYPES)}")
        if self.type == "choice":
            if not self.values:
                raise ConfigError(f"{where}.values is empty: list the choices")
            return
        if self.low is None or self.high is None or self.low >= self.high:
            raise ConfigError(f"{where}: needs low < high (got low={self.low}, high={self.high})")
        if key.startswith("loss.lambda") and self.low < 0:
            raise ConfigError(f"{where}.low={self.low} is negative: loss weights must be >= 0")
        if self.type in ("loguniform", "logint") and self.low <= 0:
            raise ConfigError(f"{where}.low={self.low}: a log scale needs low > 0, e.g. low: {self.high / 1000:g}")
        if self.type in ("int", "logint") and not (float(self.low).is_integer() and float(self.high).is_integer()):
            raise ConfigError(f"{where}: {self.type} needs whole-number bounds (got {self.low}, {self.high})")
        if self.q is not None and (self.q <= 0 or self.type not in ("uniform", "int")):
            raise ConfigError(f"{where}.q={self.q}: q must be > 0, on uniform or int (Optuna quantises no log scale)")


@dataclasses.dataclass
class Scheduler:
    type: str = "asha"
    metric: str = "val/rec_loss"
    mode: str = "min"
    grace_period: int = 1
    reduction_factor: int = 2

    def __post_init__(self):
        if self.type != "asha":
            raise ConfigError(f"sweep.search.scheduler.type='{self.type}': only asha is supported")
        if self.mode not in ("min", "max"):
            raise ConfigError(f"sweep.search.scheduler.mode='{self.mode}': use min or max")
        if self.reduction_factor < 2:
            raise ConfigError(f"sweep.search.scheduler.reduction_factor={self.reduction_factor}: use 2 or more")


@dataclasses.dataclass
class Search:
    """An Optuna sampler (TPE by default) over `space`; `num_samples` trials. Several objectives: `metric` and
    `mode` as lists of one length (e.g. [val/rec_loss, val/probe_r2], [min, max]); Optuna then searches the Pareto
    front, and the table marks its points."""

    metric: Any = "probe/mse"  # one key, or a list of keys
    mode: Any = "min"  # min | max, or one per metric
    num_samples: int = 8
    space: dict[str, Param] = dataclasses.field(default_factory=dict)
    scheduler: Scheduler | None = None
    sampler: str = "tpe"  # Optuna's: tpe | random | cmaes | gp | qmc
    seed: int = 0  # the sampler's

    @property
    def objectives(self) -> list[tuple[str, str]]:
        metrics = list(self.metric) if isinstance(self.metric, (list, tuple, ListConfig)) else [self.metric]
        modes = list(self.mode) if isinstance(self.mode, (list, tuple, ListConfig)) else [self.mode] * len(metrics)
        return list(zip(metrics, modes)) if len(metrics) == len(modes) else []

    def __post_init__(self):
        if not self.space:
            raise ConfigError("sweep.search.space is empty: name at least one key to search")
        if self.num_samples < 1:
            raise ConfigError(f"sweep.search.num_samples={self.num_samples}: must be >= 1")
        if self.sampler not in SAMPLERS:
            raise ConfigError(f"sweep.search.sampler='{self.sampler}': {closest(self.sampler, SAMPLERS)}")
        for key, p in self.space.items():
            p.check(key)
        if not self.objectives:
            raise ConfigError(f"sweep.search: metric {self.metric} and mode {self.mode} differ in length: give one "
                              "mode per metric")
        for _, mode in self.objectives:
            if mode not in ("min", "max"):
                raise ConfigError(f"sweep.search.mode='{mode}': use min or max")


@dataclasses.dataclass
class Resources:
    cpu: float = 1.0
    gpu: Any = "auto"  # auto: a GPU fraction when the cluster has GPUs, else CPU; or an explicit fraction

    def __post_init__(self):
        if not (self.gpu == "auto" or isinstance(self.gpu, (int, float)) and self.gpu >= 0):
            raise ConfigError(f"sweep.resources.gpu={self.gpu!r}: use auto or a fraction like 0.25")


@dataclasses.dataclass
class Paper:
    """The paper's numbers for this sweep's table: values[row][metric], and where they come from."""

    source: str = ""  # e.g. "Tab. B.10, average over four datasets"
    values: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class Deviation:
    """One departure of the sweep's recipe from the paper's protocol, and why (zoo results prints it)."""

    what: str = "???"     # e.g. "FDM steps: 200 (the paper's FDMs train on 8000 clips)"
    reason: str = "???"   # the measurement or constraint that justified it, with its numbers


@dataclasses.dataclass
class Report:
    metrics: list[str] = dataclasses.field(default_factory=list)
    table: str = ""  # the paper table the sweep reproduces (zoo table)
    rows: list[str] = dataclasses.field(default_factory=list)  # config keys naming a row; default: the grid keys
    paper: Paper | None = None
    claims: list[str] = dataclasses.field(default_factory=list)  # zoo.analysis.claims: e.g. "at > adaln on util/U@15"
    note: str = ""  # how this sweep differs from the paper's setting (zoo results prints it)
    # departures of the recipe from the paper's protocol, each with its reason; a verdict under any of them is "under
    # this recipe". Chosen for the table as a whole, before its verdict is seen (docs/learning.md)
    deviations: list[Deviation] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class SweepSpec:
    name: str = "???"
    description: str = ""
    base: Base = dataclasses.field(default_factory=Base)
    pretrain: Pretrain | None = None
    grid: dict[str, list[Any]] = dataclasses.field(default_factory=dict)
    search: Search | None = None
    resources: Resources = dataclasses.field(default_factory=Resources)
    max_concurrent: int = 2
    max_failures: int = 1  # retries of a failed trial (from its last checkpoint) before it counts as failed
    report: Report = dataclasses.field(default_factory=Report)

    def __post_init__(self):
        if self.name in ("", "???"):
            raise ConfigError("sweep.name is missing: give the sweep a name")
        for key, values in self.grid.items():
            if not values:
                raise ConfigError(f"sweep.grid.{key} is empty: list at least one value or remove the axis")
            seen = [json.dumps(v, sort_keys=True, default=str) for v in values]
            repeated = next((values[i] for i, v in enumerate(seen) if v in seen[:i]), None)
            if len(set(seen)) < len(seen):
                raise ConfigError(f"sweep.grid.{key} lists {repeated!r} twice: identical trials would count as two "
                                  "seeds or rows; list each value once")
        if self.search is not None:
            if set(self.grid) - {"seed"}:
                raise ConfigError("sweep.grid and sweep.search combine only on a seed axis (grid: {seed: [0, 1, 2]}: "
                                  "each sampled point runs once per seed); put other categorical axes in search.space "
                                  "as {type: choice, values: [...]}")
            if self.grid.get("seed") and "seed" in self.search.space:
                raise ConfigError("sweep: seed is both a grid axis (each point once per seed) and in search.space; "
                                  "keep one of them")
            if len(self.search.objectives) > 1 and self.grid.get("seed"):
                raise ConfigError("sweep.search with several metrics cannot repeat points over seeds (Tune's Repeater "
                                  "averages one metric): drop grid.seed, or search one metric")
        if self.max_concurrent < 1:
            raise ConfigError("sweep.max_concurrent must be >= 1")
        if self.max_failures < 0:
            raise ConfigError(f"sweep.max_failures={self.max_failures}: 0 (a failure is final) or more retries")


@dataclasses.dataclass
class Trial:
    name: str  # e.g. "fdm=at seed=1"
    overrides: list[str]  # everything after the base's
    params: dict[str, Any]  # the grid point


TRIAL_INDEX = "__trial_index__"  # Tune's Repeater: which repeat (seed) of a sampled point a trial is


def sweep_dirs() -> list[Path]:
    """Where a bare sweep name is looked up: the project folder's sweeps/ first (as plugins and conf/), then the
    sweeps shipped with zoo."""
    from zoo import project_root

    return [project_root() / "sweeps", SHIPPED_SWEEPS]


def sweep_names() -> list[str]:
    return sorted({p.stem for d in sweep_dirs() for p in d.glob("*.yaml")})


def find(file: str) -> Path:
    """A path, or a bare name looked up in ./sweeps, then in the shipped sweeps."""
    if Path(file).is_dir():
        raise ConfigError(f"sweep file '{file}' is a directory: give a YAML file in it, e.g. {file}/NAME.yaml")
    candidates = [Path(file)] + [d / name for d in sweep_dirs() for name in (file, f"{file}.yaml")]
    for path in candidates:
        if path.is_file():
            return path
    raise ConfigError(f"sweep file '{file}' not found (looked in ./, ./sweeps and zoo's shipped sweeps): "
                      f"{closest(Path(file).stem, sweep_names())}")


def load(file: str, overrides: list[str] = ()) -> SweepSpec:
    return load_trials(file, overrides)[0]


def load_trials(file: str, overrides: list[str] = ()) -> tuple[SweepSpec, list]:
    """The validated spec and its trials' composed configs (one for a search: the base and a sampled point)."""
    spec, file_rows = _typed(file, overrides)
    return spec, validate(spec, file_rows)


def read(file: str, overrides: list[str] = ()) -> SweepSpec:
    """The spec, its trials not composed (each costs a Hydra composition): for reading a file's report or
    description, where `load` is for running it."""
    return _typed(file, overrides)[0]


def _typed(file: str, overrides: list[str]) -> tuple[SweepSpec, dict[str, str] | None]:
    path = find(file)
    try:
        node = OmegaConf.load(path)
    except yaml.MarkedYAMLError as err:  # the line and the problem, e.g. "found duplicate key name"
        line = f":{err.problem_mark.line + 1}" if err.problem_mark else ""
        raise ConfigError(f"{path}{line}: not valid YAML: {err.problem or err.context}") from None
    except (yaml.YAMLError, OmegaConfBaseException, OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not readable YAML ({type(err).__name__}: {str(err).splitlines()[0]})") from None
    if not isinstance(node, DictConfig):
        raise ConfigError(f"{path}: a sweep file is a mapping (name:, base:, grid: ...), not a "
                          f"{'list' if isinstance(node, ListConfig) else type(node).__name__}")
    file_rows = None  # the rows of the file as written: a cut grid may leave some out, but not invent any
    if overrides:
        named = _named_values(node)
        from zoo.analysis.claims import row_names  # scipy: not in the trial workers, which only compose

        with contextlib.suppress(ConfigError):
            file_rows = row_names(report_rows(typed_config(SweepSpec, node, "sweep")))
        try:
            node = OmegaConf.merge(node, OmegaConf.from_dotlist(list(overrides)))
        except OmegaConfBaseException as err:
            raise ConfigError(f"sweep overrides {' '.join(overrides)}: {str(err).splitlines()[0]}") from None
        except yaml.YAMLError as err:  # a value OmegaConf hands to YAML, e.g. a list holding an unquoted `k=[v]`
            raise ConfigError(f"sweep overrides {' '.join(overrides)}: a value is not valid YAML "
                              f"({getattr(err, 'problem', None) or err}); quote an item that holds [ ] or =, "
                              "e.g. \"base.overrides=['eval.metrics=[probe]',train.steps=400]\"") from None
        _select_named(node, named)
    return typed_config(SweepSpec, node, "sweep"), file_rows


def _named_values(node: DictConfig) -> dict[str, tuple[dict[str, Any], bool]]:
    """The file's named mapping values per grid axis: {axis: ({name: mapping}, whether every value is one)}."""
    grid = node.get("grid") or {}
    out = {}
    for axis, values in grid.items():
        if isinstance(values, ListConfig):
            named = {str(v["name"]): v for v in values if isinstance(v, DictConfig) and "name" in v}
            if named:
                out[axis] = (named, len(named) == len(values))
    return out


def _select_named(node: DictConfig, named: dict[str, tuple[dict[str, Any], bool]]) -> None:
    """`"grid.rung=[minimal,+aq_idm]"` picks the file's named mappings by name; on an axis that also has plain values
    (presets), a name that is not a mapping's stays a plain value."""
    for axis, (by_name, only_named) in named.items():
        values = (node.get("grid") or {}).get(axis)
        if not isinstance(values, ListConfig):
            continue
        picked = []
        for value in values:
            if isinstance(value, DictConfig):
                picked.append(value)
            elif str(value) in by_name:
                picked.append(by_name[str(value)])
            elif only_named:
                raise ConfigError(f"sweep.grid.{axis}: no value named '{value}' in the file; "
                                  f"{closest(str(value), list(by_name))}")
            else:
                picked.append(value)
        node.grid[axis] = picked


def base_overrides(spec: SweepSpec) -> list[str]:
    b = spec.base
    return [f"preset={b.preset}", f"scale={b.scale}", f"data={b.data}", *b.overrides]


def trial_count(spec: SweepSpec) -> int:
    return spec.search.num_samples * max(1, len(search_seeds(spec))) if spec.search else len(trials(spec))


def search_seeds(spec: SweepSpec) -> list:
    """A search's seeds (its `grid: {seed: [...]}`): each sampled point trains once per seed, and the searcher is
    told the mean over them. Empty for a grid sweep, or a search without a seed axis."""
    return list(spec.grid.get("seed", [])) if spec.search is not None else []


def trials(spec: SweepSpec) -> list[Trial]:
    """The grid's cartesian product (one trial when there is no grid); search trials are sampled by Optuna.

    An axis value may be a mapping of several overrides, e.g. {preset: act_lam, loss.lambda_v: 0}; its optional
    `name` key labels it in the trial name (`rung=minimal seed=0`) instead of the overrides it stands for."""
    keys = list(spec.grid)
    out = []
    for values in itertools.product(*(spec.grid[k] for k in keys)):
        params: dict[str, Any] = {}
        setter: dict[str, str] = {}  # override key -> the axis that set it
        labels: list[tuple[str, Any]] = []
        for key, value in zip(keys, values):
            if isinstance(value, dict):
                value = dict(value)
                label = value.pop("name", None)
                labels += [(key, label)] if label is not None else list(value.items())
            else:
                labels.append((key, value))
                value = {key: value}
            for override in value:
                if override in setter:  # one axis would silently overwrite the other's value
                    grouped = setter[override] if setter[override] != override else key
                    raise ConfigError(f"sweep.grid: the axes '{setter[override]}' and '{key}' both set {override}: "
                                      f"drop one (to run some of '{grouped}', name its values: "
                                      f"grid.{grouped}=[...])")
                setter[override] = key
            params.update(value)
        overrides = [f"{k}={value_text(v)}" for k, v in params.items()]
        out.append(Trial(grid_name(labels) or spec.name, overrides, params))
    return out


def trial_overrides(config: dict) -> list[str]:
    """A Tune trial config's overrides: the grid point's, or the base plus Optuna's sampled values."""
    overrides = config["trial"]["overrides"] if "trial" in config else config["overrides"]
    seed = repeat_seed(config)
    return list(overrides) + [f"{k}={v}" for k, v in config.get("search", {}).items()] + (
        [f"seed={seed}"] if seed is not None else [])


def repeat_seed(config: dict):
    """The seed of a search trial that repeats its sampled point once per seed; None otherwise."""
    return config["seeds"][config[TRIAL_INDEX]] if config.get("seeds") else None


def validate(spec: SweepSpec, file_rows: dict[str, str] | None = None) -> list:
    """Every trial composed and its model built: -> the trials' configs (the spec's own fields were checked when it
    was typed, by its dataclasses)."""
    # Every trial composes and builds (on the meta device: no memory): unknown components, keys, bad values and
    # inconsistent sizes fail here, before any trial starts.
    import torch

    points = trials(spec) if spec.search is None else trials(spec)[:1]  # a search: its first seed stands for all
    configs, built = [], set()
    for trial in points:
        run, shape = _trial_config(spec, trial), seedless(trial)
        if shape not in built:  # a seed changes no shape
            built.add(shape)
            with torch.device("meta"):
                build_lam(run)
        configs.append(run)
    if spec.search is not None:
        _check_search(spec.search, configs[0])
    _check_report(spec, configs, file_rows)
    return configs


def seedless(trial: Trial) -> tuple[str, ...]:
    """A trial's overrides but its seed: trials equal in these differ in seed alone."""
    return tuple(o for o in trial.overrides if o.split("=", 1)[0] != "seed")


def _trial_config(spec: SweepSpec, trial: Trial) -> RunConfig:
    """A trial's config, as load_config composes it. Trials that differ in seed alone share one composition: the
    seed is set in a copy before its interpolations are resolved, as Hydra's last override would set it."""
    cfg = composed(base_overrides(spec) + list(seedless(trial)) + _search_probe(spec))
    if "seed" in trial.params:
        cfg.seed = trial.params["seed"]
    return finish(cfg)


SAMPLERS = ("tpe", "random", "cmaes", "gp", "qmc")
PARAM_TYPES = ("uniform", "loguniform", "int", "logint", "choice")


def _check_report(spec: SweepSpec, configs: list, file_rows: dict[str, str] | None = None) -> None:
    """A table column that no trial logs would stay empty: name it now. A row of the paper block or a claim must be
    one of the grid's; a cut grid (`"grid.fdm=[add,at]"`) skips those of the file's rows it left out, in one line."""
    from zoo.analysis.claims import parse, resolve, row_names
    from zoo.metrics import produces

    families = sorted({f for run in configs for f in run.eval.metrics})

    def check(key: str, where: str) -> None:
        if not (key.startswith(("val/", "train/")) or produces(families, key)):
            raise ConfigError(f"{where}: no trial logs '{key}' (their eval.metrics: {', '.join(families) or 'none'}); "
                              "fix the key or add its family (`zoo list metrics`)")

    names = row_names(report_rows(spec))
    skipped: list[str] = []

    def row(name: str, where: str) -> None:
        if name not in names and file_rows is not None and name in file_rows:
            skipped.append(name)  # in the file, not in this cut of its grid
            return
        resolve(name, names, where)

    for key in spec.report.metrics:
        check(key, "sweep.report.metrics")
    if spec.report.paper is not None:
        for name, values in spec.report.paper.values.items():
            row(name, "sweep.report.paper.values")
            for key in values:
                check(key, f"sweep.report.paper.values.{name}")
    for i, text in enumerate(spec.report.claims):
        where = f"sweep.report.claims[{i}]"
        claim = parse(text, where)
        check(claim.metric, where)
        for name in (r for g in claim.groups for r in g):
            row(name, where)
    if skipped:
        print(f"[sweep] not in this grid, so their paper values and claims are skipped: "
              f"{', '.join(dict.fromkeys(skipped))}", file=sys.stderr)


def report_rows(spec: SweepSpec) -> list[str]:
    """The table's row labels, in trial order (search trials are one row each, named only once they run)."""
    return list(dict.fromkeys(row_label(t.name, spec.report.rows or None) for t in trials(spec)))


def _check_search(s: Search, run) -> None:
    """What Tune would reject (or silently ignore) only once trials run."""
    from zoo.metrics import produces
    from zoo.train import VAL_KEYS, VAL_PROBE

    families = list(run.eval.metrics)
    validation = [f"val/{k}" for k in VAL_KEYS] + [VAL_PROBE]
    for metric, _ in s.objectives:
        if not (produces(families, metric) or metric in validation):
            raise ConfigError(f"sweep.search.metric='{metric}': no trial reports it (their eval.metrics: "
                              f"{', '.join(families) or 'none'}); add the family that logs it to eval.metrics in "
                              "base.overrides (`zoo list metrics`), or search on a val/ loss")
    if s.scheduler is None:
        return
    sc = s.scheduler
    if sc.metric not in validation:
        raise ConfigError(f"sweep.search.scheduler.metric='{sc.metric}' is not logged at each validation, so ASHA "
                          f"cannot compare trials part-way: use one of {', '.join(validation)}")
    steps, every = run.train.steps, run.train.ckpt_every
    if not 1 <= sc.grace_period <= steps:
        raise ConfigError(f"sweep.search.scheduler.grace_period={sc.grace_period} must be between 1 and the trials' "
                          f"train.steps={steps} (ASHA's max_t): lower it, e.g. to {max(1, min(every, steps // 2))}")


def trial_steps(spec: SweepSpec) -> int:
    """The trials' train.steps: ASHA's max_t."""
    return load_config(base_overrides(spec) + _search_probe(spec)).train.steps


def _search_probe(spec: SweepSpec) -> list[str]:
    """One point of the search space, so its keys are validated with the rest."""
    if spec.search is None:
        return []
    out = []
    for key, p in spec.search.space.items():
        v = p.values[0] if p.type == "choice" else (int(p.low) if p.type == "int" else p.low)
        out.append(f"{key}={value_text(v)}")
    return out


def spec_hash(spec: SweepSpec) -> str:
    return hashlib.sha256(json.dumps(dataclasses.asdict(spec), sort_keys=True, default=str).encode()).hexdigest()[:12]
