"""The sweep file: schema, validation with one-line errors, and expansion into trials."""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from pathlib import Path
from typing import Any

import yaml
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from registry import ConfigError, closest, typed_config
from zoo import PROJECT_ROOT
from zoo.config import load_config

SWEEPS_DIR = PROJECT_ROOT / "sweeps"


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


@dataclasses.dataclass
class Param:
    type: str = "uniform"  # uniform | loguniform | int | choice
    low: float | None = None
    high: float | None = None
    values: list[Any] | None = None


@dataclasses.dataclass
class Scheduler:
    type: str = "asha"
    metric: str = "val/rec_loss"
    mode: str = "min"
    grace_period: int = 1
    reduction_factor: int = 2


@dataclasses.dataclass
class Search:
    """Optuna TPE over `space`; `num_samples` trials."""

    metric: str = "probe/mse"
    mode: str = "min"
    num_samples: int = 8
    space: dict[str, Param] = dataclasses.field(default_factory=dict)
    scheduler: Scheduler | None = None


@dataclasses.dataclass
class Resources:
    cpu: float = 1.0
    gpu: Any = "auto"  # auto: a GPU fraction when the cluster has GPUs, else CPU; or an explicit fraction


@dataclasses.dataclass
class Report:
    metrics: list[str] = dataclasses.field(default_factory=list)
    table: str = ""  # the paper table the sweep reproduces (zoo table)
    rows: list[str] = dataclasses.field(default_factory=list)  # config keys naming a row; default: the grid keys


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
    report: Report = dataclasses.field(default_factory=Report)


@dataclasses.dataclass
class Trial:
    name: str  # e.g. "fdm=at seed=1"
    overrides: list[str]  # everything after the base's
    params: dict[str, Any]  # the grid point


def find(file: str) -> Path:
    """A path, or a bare name looked up in sweeps/."""
    candidates = [Path(file), SWEEPS_DIR / file, SWEEPS_DIR / f"{file}.yaml"]
    for path in candidates:
        if path.is_file():
            return path
    known = sorted(p.stem for p in SWEEPS_DIR.glob("*.yaml"))
    raise ConfigError(f"sweep file '{file}' not found (looked in ./ and sweeps/): {closest(Path(file).stem, known)}")


def load(file: str, overrides: list[str] = ()) -> SweepSpec:
    path = find(file)
    try:
        node = OmegaConf.load(path)
    except (yaml.YAMLError, OmegaConfBaseException, OSError) as err:
        raise ConfigError(f"{path}: not valid YAML ({str(err).splitlines()[0]})") from None
    if overrides:
        node = OmegaConf.merge(node, OmegaConf.from_dotlist(list(overrides)))
    spec = typed_config(SweepSpec, node, "sweep")
    validate(spec)
    return spec


def base_overrides(spec: SweepSpec) -> list[str]:
    b = spec.base
    return [f"preset={b.preset}", f"scale={b.scale}", f"data={b.data}", *b.overrides]


def _value(v: Any) -> str:
    return json.dumps(v) if isinstance(v, (list, dict)) else str(v)


def trials(spec: SweepSpec) -> list[Trial]:
    """The grid's cartesian product (one trial when there is no grid); search trials are sampled by Optuna.

    An axis value may be a mapping of several overrides, e.g. {preset: act_lam, loss.lambda_v: 0}; its optional
    `name` key labels it in the trial name (`rung=minimal seed=0`) instead of the overrides it stands for."""
    keys = list(spec.grid)
    out = []
    for values in itertools.product(*(spec.grid[k] for k in keys)):
        params: dict[str, Any] = {}
        labels: list[str] = []
        for key, value in zip(keys, values):
            if isinstance(value, dict):
                value = dict(value)
                label = value.pop("name", None)
                labels += [f"{key}={label}"] if label is not None else [f"{k}={_value(v)}" for k, v in value.items()]
                params.update(value)
            else:
                labels.append(f"{key}={_value(value)}")
                params[key] = value
        overrides = [f"{k}={_value(v)}" for k, v in params.items()]
        out.append(Trial(" ".join(labels) or spec.name, overrides, params))
    return out


def trial_overrides(config: dict) -> list[str]:
    """A Tune trial config's overrides: the grid point's, or the base plus Optuna's sampled values."""
    overrides = config["trial"]["overrides"] if "trial" in config else config["overrides"]
    return list(overrides) + [f"{k}={v}" for k, v in config.get("search", {}).items()]


def validate(spec: SweepSpec) -> None:
    if spec.name in ("", "???"):
        raise ConfigError("sweep.name is missing: give the sweep a name")
    for key, values in spec.grid.items():
        if not values:
            raise ConfigError(f"sweep.grid.{key} is empty: list at least one value or remove the axis")
    if spec.search is not None:
        if spec.grid:
            raise ConfigError("sweep.grid and sweep.search cannot be combined: put categorical axes (seeds too) in "
                              "search.space as {type: choice, values: [...]}")
        if not spec.search.space:
            raise ConfigError("sweep.search.space is empty: name at least one key to search")
        for key, p in spec.search.space.items():
            if p.type not in ("uniform", "loguniform", "int", "choice"):
                raise ConfigError(f"sweep.search.space.{key}.type='{p.type}': use uniform, loguniform, int or choice")
            if p.type == "choice" and not p.values:
                raise ConfigError(f"sweep.search.space.{key}.values is empty: list the choices")
            if p.type != "choice" and (p.low is None or p.high is None or p.low >= p.high):
                raise ConfigError(f"sweep.search.space.{key}: needs low < high")
            if key.startswith("loss.lambda") and p.type != "choice" and p.low < 0:
                raise ConfigError(f"sweep.search.space.{key}.low={p.low} is negative: loss weights must be >= 0")
        if spec.search.mode not in ("min", "max"):
            raise ConfigError(f"sweep.search.mode='{spec.search.mode}': use min or max")
    if spec.max_concurrent < 1:
        raise ConfigError("sweep.max_concurrent must be >= 1")
    gpu = spec.resources.gpu
    if not (gpu == "auto" or isinstance(gpu, (int, float)) and gpu >= 0):
        raise ConfigError(f"sweep.resources.gpu={gpu!r}: use auto or a fraction like 0.25")
    if spec.pretrain is not None:
        from components.lam import PARTS

        for part in spec.pretrain.freeze:
            if part not in PARTS:
                raise ConfigError(f"sweep.pretrain.freeze: unknown part '{part}' (parts: {', '.join(PARTS)})")
    # Every trial composes: unknown components, keys and bad values fail here, before any trial starts.
    for trial in trials(spec):
        load_config(base_overrides(spec) + trial.overrides + _search_probe(spec))


def _search_probe(spec: SweepSpec) -> list[str]:
    """One point of the search space, so its keys are validated with the rest."""
    if spec.search is None:
        return []
    out = []
    for key, p in spec.search.space.items():
        v = p.values[0] if p.type == "choice" else (int(p.low) if p.type == "int" else p.low)
        out.append(f"{key}={_value(v)}")
    return out


def spec_hash(spec: SweepSpec) -> str:
    return hashlib.sha256(json.dumps(dataclasses.asdict(spec), sort_keys=True, default=str).encode()).hexdigest()[:12]
