"""Compose the config with Hydra and turn it into components: `load_config` -> `build_lam`."""
from __future__ import annotations

import copy
import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException, HydraException, MissingConfigException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException

from components.lam import LAM, PARTS
from components.losses import LossConfig
from registry import SLOTS, ConfigError, Dims, Part, closest, typed_config
from zoo import CONF_DIR, plugins
from zoo.data.sources import DataConfig, data_config
from zoo.metrics import family_config  # the eval families are typed here, as the components are
from zoo.store.backend import EXPERIMENT
from zoo.store.tags import Tag

MODEL_SLOTS = ("encoder", "processor", "adapter", "idm", "bottleneck", "fdm", "decoder")


def groups(group: str) -> list[str]:
    """The YAML options of a config group, e.g. groups('preset'): zoo's and the project's own (zoo/plugins.py)."""
    return sorted({p.stem for folder in _conf_folders() for p in (folder / group).glob("*.yaml")})


def _conf_folders() -> list:
    """zoo's conf/ and, where the project has one, its own (zoo/plugins.py)."""
    user = plugins.user_conf()
    return [CONF_DIR, *([user] if user else [])]


def _search_path() -> list[str]:
    """The project's `conf/` after zoo's own, as a Hydra override (none when there is no such folder)."""
    folder = plugins.user_conf()
    return [f"hydra.searchpath=[file://{folder.resolve()}]"] if folder else []


def _normalise(override: str) -> str:
    """`idm.hidden=64` may add a key the YAML does not list; the component's typed config validates it later."""
    key = override.split("=", 1)[0]
    if "=" in override and "." in key and key[0] not in "+~" and key.split(".", 1)[0] in MODEL_SLOTS:
        return "++" + override
    return override


def _sweep_hint(override) -> ConfigError:
    """`fdm=at,add` or `seed=range(3)` is Hydra's multirun syntax: in zoo a sweep file's grid runs it."""
    sweep = override.value()
    values = list(getattr(sweep, "list", None) or [])
    if not values and hasattr(sweep, "start"):  # range(start, stop, step)
        values = list(range(int(sweep.start), int(sweep.stop), int(sweep.step or 1)))
    key = override.key_or_group
    grid = f"grid: {{{key}: [{', '.join(map(str, values))}]}}" if values else f"grid: {{{key}: [...]}}"
    return ConfigError(f"'{override.input_line}' is a sweep: zoo train runs one config; put `{grid}` in a sweep "
                       "file and run `zoo sweep FILE` (zoo/sweeps/*.yaml are examples)")


def _parse(overrides: list[str]) -> None:
    """Hydra's override grammar, checked before composing: syntax errors and multirun values get one line."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except OverrideParseException as err:
        reason = err.message.splitlines()[0] if err.message else "syntax error"
        raise ConfigError(f"override '{err.override}' is not key=value ({reason}), e.g. train.lr=0.001") from None
    for override in parsed:
        if override.is_sweep_override():
            raise _sweep_hint(override)


def _unknown_key(key: str) -> ConfigError:
    """An override of a key the config does not have, with the closest key beside it."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        base = compose("config", overrides=_search_path())
    parent, _, leaf = key.rpartition(".")
    node = OmegaConf.select(base, parent) if parent else base
    keys = list(node.keys()) if isinstance(node, DictConfig) else []
    return ConfigError(f"unknown config key '{key}': {closest(leaf, keys)}")


def _explain(err: Exception, overrides: list[str]) -> ConfigError:
    """Hydra's and OmegaConf's exceptions -> one line, by their type and attributes."""
    if isinstance(err, MissingConfigException) and err.missing_cfg_file and "/" in err.missing_cfg_file:
        group, _, option = err.missing_cfg_file.rpartition("/")
        hint = SLOTS[group].hint if group in SLOTS else ""  # a component slot: how to add one of your own
        return ConfigError(f"unknown {group} '{option}': {closest(option, err.options or groups(group))}{hint}")
    cause = err.__cause__ if isinstance(err, ConfigCompositionException) else err
    if isinstance(cause, (ConfigAttributeError, ConfigKeyError)) and cause.full_key:
        return _unknown_key(str(cause.full_key))
    if isinstance(cause, OmegaConfBaseException) and getattr(cause, "full_key", None):
        return ConfigError(f"{cause.full_key}: {str(cause.msg).splitlines()[0]}")
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    return ConfigError(f"overrides {' '.join(overrides)}: {text}")


def load_config(overrides: list[str] | tuple[str, ...] = (), config_name: str = "config") -> RunConfig:
    """The typed run config for hydra-style overrides like ['preset=baseline', 'scale=tiny', 'idm=aq']: the one
    door through which a run's config enters; everything below it takes the typed parts."""
    return finish(composed(overrides, config_name))


def composed(overrides: list[str] | tuple[str, ...] = (), config_name: str = "config") -> DictConfig:
    """Hydra's composition, unresolved and unvalidated (`finish` does both): a copy of the one this process made for
    the same overrides and YAML files, as a composition costs ~0.3 s and a sweep file's validation makes dozens."""
    plugins.load()  # a user's own components register before their names are looked up
    overrides = tuple(_normalise(o) for o in overrides)
    return copy.deepcopy(_composed(overrides, config_name, tuple(_search_path()), _yaml_signature()))


@functools.lru_cache(maxsize=512)
def _composed(overrides: tuple[str, ...], config_name: str, search_path: tuple[str, ...], _files) -> DictConfig:
    _parse(list(overrides))
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            return compose(config_name, overrides=[*overrides, *search_path])
    except (HydraException, OmegaConfBaseException) as err:
        raise _explain(err, list(overrides)) from None


def _yaml_signature() -> tuple:
    """Every config YAML's path, size and mtime: a composition is reused only while none of them changed."""
    stats = ((p, p.stat()) for folder in _conf_folders() for p in sorted(folder.rglob("*.yaml")))
    return tuple((str(p), st.st_size, st.st_mtime_ns) for p, st in stats)


def finish(cfg: DictConfig) -> RunConfig:
    """A composed (or stored) config, its interpolations resolved in place, typed: a wrong key, type or value fails
    here, naming its key path, before any of it runs."""
    OmegaConf.resolve(cfg)
    return run_config(cfg)


def stored_config(container: dict) -> RunConfig:
    """A run's config as its checkpoint stored it, typed. Sections that gain keys as zoo grows (train, loss, eval,
    tracking) take today's defaults at its scale for the keys it predates; its model, dims and data are its own."""
    cfg = OmegaConf.create(container)
    today = OmegaConf.to_container(composed([f"scale={cfg.get('scale', 'cpu')}"]), resolve=True)
    for key in ("train", "loss", "eval", "tracking"):
        cfg[key] = OmegaConf.merge(today[key], cfg.get(key) or {})
    return finish(cfg)


SCHEDULES = ("constant", "cosine")  # the learning rate over train.steps


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """The `train` node, typed: a wrong type or range fails at config time, naming the key. Its defaults are in
    zoo/conf/config.yaml (with what each key means) and the scales, nowhere else."""

    steps: int
    batch_size: int
    lr: float
    betas: list[float]
    weight_decay: float
    grad_clip: float
    schedule: str
    val_every: int
    val_windows: int
    ckpt_every: int
    bf16: bool
    compile: bool
    threads: int
    run_dir: str | None
    init_from: str | None
    init_parts: list[str]
    freeze: list[str]

    def __post_init__(self):
        for key in ("steps", "batch_size", "val_every", "val_windows", "ckpt_every"):
            if getattr(self, key) < 1:
                raise ValueError(f"train.{key}={getattr(self, key)}: must be >= 1")
        for key in ("lr", "grad_clip"):
            if not (math.isfinite(getattr(self, key)) and getattr(self, key) > 0):
                raise ValueError(f"train.{key}={getattr(self, key)}: must be a finite number > 0")
        if not (math.isfinite(self.weight_decay) and self.weight_decay >= 0):
            raise ValueError(f"train.weight_decay={self.weight_decay}: must be a finite number >= 0")
        if len(self.betas) != 2 or not all(0 <= b < 1 for b in self.betas):
            raise ValueError(f"train.betas={self.betas}: two numbers in [0, 1), e.g. [0.9, 0.999]")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"train.schedule={self.schedule}: one of {', '.join(SCHEDULES)}")
        if self.threads < 0:
            raise ValueError(f"train.threads={self.threads}: 0 (a share of the cores) or more")
        for key in ("init_parts", "freeze"):
            unknown = [p for p in getattr(self, key) if p not in PARTS]
            if unknown:
                raise ValueError(f"train.{key}: unknown part '{unknown[0]}' (parts: {', '.join(PARTS)})")


def _train_config(cfg: DictConfig) -> TrainConfig:
    try:
        return typed_config(TrainConfig, cfg.train, "train")
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError(str(err)) from None


def _loss_config(cfg: DictConfig) -> LossConfig:
    try:
        return typed_config(LossConfig, cfg.loss, "loss")
    except ValueError as err:
        raise ConfigError(str(err)) from None


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """The `eval` node, typed: the metric families to run (in order), on how many held-out windows, each family's
    typed config (every family the node configures or `metrics` names), and the dataset probed besides."""

    metrics: tuple[str, ...]
    windows: int
    probe_data: str | None
    families: Mapping[str, Any]


@dataclasses.dataclass(frozen=True)
class TrackingConfig:
    uri: str | None
    experiment: str
    system_metrics: float


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """One run's config, typed once (`load_config`, `finish`): what train, data, evaluate, metrics and planning read.
    `yaml` is the resolved DictConfig it was typed from, kept only to log, key and store the config as written."""

    seed: int
    device: str
    scale: str
    preset: str
    train: TrainConfig
    loss: LossConfig
    dims: Dims
    data: DataConfig
    parts: Mapping[str, Part]  # each model slot's component and its typed config at the run's scale
    eval: EvalConfig
    tracking: TrackingConfig
    yaml: DictConfig

    def params(self) -> dict[str, str]:
        """The resolved config as MLflow params: dotted keys, values as strings (MLflow caps them at 6000 chars). A
        component's sizes are logged as they apply at the run's scale (`fdm.depth`), not per scale, so runs compare
        on what was built."""
        container = OmegaConf.to_container(self.yaml, resolve=True)
        for slot in MODEL_SLOTS:
            if slot in self.yaml:
                container[slot] = OmegaConf.to_container(component_node(self.yaml, slot), resolve=True)
        out: dict[str, str] = {}

        def walk(node, prefix):
            if isinstance(node, dict):
                for k, v in node.items():
                    walk(v, f"{prefix}{k}.")
            else:
                out[prefix[:-1]] = str(node)[:6000]

        walk(container, "")
        return out

    def tags(self) -> dict[str, str]:
        """What the run is: its preset (the one it started from, so `tags.preset = 'act_lam'` finds every run built
        on it), with `zoo.changed` naming the slots changed from it, every slot's component, and its seed."""
        changed = changed_slots(self)
        return {
            "preset": self.preset,
            **({Tag.BASE_PRESET: self.preset, Tag.CHANGED: " ".join(f"{k}={v}" for k, v in changed.items())}
               if changed else {}),
            **{slot: part.entry.name for slot, part in self.parts.items()},
            "scale": self.scale,
            "seed": str(self.seed),
            "dataset": str(self.yaml.data.get("name", self.yaml.data.get("source", "unknown"))),  # as written
        }

    def config_yaml(self) -> str:
        """The config.yaml a run logs: as `resolved` builds it."""
        return OmegaConf.to_yaml(resolved(self.yaml))

    def with_metrics(self, metrics: Sequence[str]) -> RunConfig:
        """The same run evaluated on other metric families (`zoo eval --metrics`); a family the run's `eval` node
        does not configure takes its defaults."""
        families = {m: self.eval.families[m] if m in self.eval.families else family_config(m)[1] for m in metrics}
        evaluation = dataclasses.replace(self.eval, metrics=tuple(metrics), families={**self.eval.families, **families})
        return dataclasses.replace(self, eval=evaluation)


def _eval_config(cfg: DictConfig) -> EvalConfig:
    node = cfg.eval
    metrics = tuple(str(m) for m in node.metrics)
    named = [k for k in node if k not in ("metrics", "windows", "probe_data")]
    families = {}
    for name in dict.fromkeys([*metrics, *named]):  # an unknown family gets did-you-mean; each one's config is typed
        families[name] = family_config(name, node.get(name))[1]
    return EvalConfig(metrics, int(node.windows), node.get("probe_data"), families)


def run_config(cfg: DictConfig) -> RunConfig:
    """A resolved config, typed: fails at config time, naming the key path, for anything the components would
    reject later."""
    plugins.load()  # a stored config may name a plugin's component
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, int):
        raise ConfigError(f"seed={cfg.seed!r}: must be an integer, e.g. seed=3")
    if cfg.device not in ("auto", "cpu", "cuda") and not str(cfg.device).startswith("cuda:"):
        raise ConfigError(f"device={cfg.device!r}: use auto, cpu, cuda or cuda:N")
    train = _train_config(cfg)
    dims = typed_config(Dims, cfg.dims, "dims")
    loss = _loss_config(cfg)
    parts = {slot: SLOTS[slot].config(component_node(cfg, slot), slot) for slot in MODEL_SLOTS}
    tracking = cfg.get("tracking") or {}
    return RunConfig(
        seed=int(cfg.seed), device=str(cfg.device), scale=str(cfg.scale), preset=str(cfg.get("preset", "custom")),
        train=train, loss=loss, dims=dims, data=data_config(cfg.data), parts=parts, eval=_eval_config(cfg),
        tracking=TrackingConfig(tracking.get("uri"), str(tracking.get("experiment", EXPERIMENT)),
                                float(tracking.get("system_metrics", 0) or 0)),
        yaml=cfg)


def component_node(cfg: DictConfig, slot: str) -> DictConfig:
    """A slot's node with its scale's sizes applied: dataclass defaults <- scales[scale] <- explicit keys."""
    node = OmegaConf.to_container(cfg[slot], resolve=True)
    sized = (node.pop("scales", None) or {}).get(cfg.scale) or {}
    return OmegaConf.merge(sized, node)


def build_lam(run: RunConfig) -> LAM:
    """The model a run config describes. Every model zoo builds (train, eval, plan, list, report, re-evaluation)
    comes through here."""
    return LAM(run.parts, run.dims)


def preset_names() -> list[str]:
    return groups("preset")


def resolved(cfg: DictConfig) -> DictConfig:
    """The config as the run builds it: each slot's typed config at the run's scale (dataclass defaults, the scale's
    sizes, explicit keys), not its raw node with a `scales:` block. `zoo train --cfg job` prints it, runs log it."""
    import dataclasses

    out = OmegaConf.to_container(cfg, resolve=True)
    for slot in MODEL_SLOTS:
        if slot in cfg:
            entry, typed = SLOTS[slot].config(component_node(cfg, slot), slot)
            fields = OmegaConf.to_container(OmegaConf.structured(typed)) if dataclasses.is_dataclass(typed) else {}
            out[slot] = {"name": entry.name, **fields}
    return OmegaConf.create(out)


def changed_slots(run: RunConfig) -> dict[str, str]:
    """The slots whose component differs from the run's preset: {slot: component}, empty for the preset as it is."""
    if run.preset not in groups("preset"):
        return {}
    base = _preset_components(run.preset, run.scale)
    return {slot: part.entry.name for slot, part in run.parts.items() if part.entry.name != base[slot]}


@functools.lru_cache(maxsize=64)
def _preset_components(preset: str, scale: str) -> dict[str, str]:
    """Each slot's component in a preset as it ships (composed once per process: a sweep's driver tags every trial)."""
    base = composed([f"preset={preset}", f"scale={scale}"])  # its names only: nothing to type
    return {slot: str(base[slot].name) for slot in MODEL_SLOTS}


def run_name(run: RunConfig) -> str:
    """`act_lam seed=0`, or what was built when slots were changed: `act_lam idm=mformer fdm=xattn seed=0`."""
    changed = " ".join(f"{k}={v}" for k, v in changed_slots(run).items())
    return " ".join(p for p in (run.preset, changed, f"seed={run.seed}") if p)
