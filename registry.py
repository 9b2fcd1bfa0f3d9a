"""Component registries: one per slot, explicit stable names, typed configs.

    @IDMS.register("aq", config=AQIDMConfig)
    class AQIDM(nn.Module): ...

    IDMS.build(node, dims, path="model.idm")  # node = {"name": "aq", **overrides}

Metric families (zoo/metrics) register the same way, with the metric keys they log:

    @METRICS.register("probe", config=ProbeConfig, keys=("probe/*",))
    def probe(inputs: EvalInputs, cfg: ProbeConfig) -> FamilyResult: ...
"""
from __future__ import annotations

import dataclasses
import difflib
import fnmatch
import functools
import importlib
import re
import typing
from collections.abc import Callable
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, MissingMandatoryValue, OmegaConfBaseException


class ConfigError(ValueError):
    """A user-facing configuration mistake; the message is one line naming the fix."""


@dataclasses.dataclass(frozen=True)
class Dims:
    """The contract dimensions shared by every component (docs/design.md section 1)."""

    feat: int = 768  # D, encoder feature width
    state: int = 128  # ds, adapter output per patch
    latent: int = 256  # dz, one latent action per transition
    grid: int = 16  # patches per side, P = grid * grid
    frames: int = 16  # T, clip length

    @property
    def patches(self) -> int:
        return self.grid * self.grid


@dataclasses.dataclass
class Entry:
    name: str
    cls: Callable
    config: type
    doc: str
    keys: tuple[str, ...] = ()  # metric families: the keys they log, as wildcards (e.g. "util/U@*")
    deterministic: tuple[str, ...] = ()  # metric families: keys equal on every seed by construction (params, FLOPs)
    chance: Callable | None = None  # metric families: key -> its chance reference (zoo.metrics.family.Chance) or None
    higher: tuple[str, ...] = ()  # metric families: keys where higher is better (the rest: lower), as wildcards
    references: Callable | None = None  # metric families: key -> the reference keys a table shows beside it
    reference_keys: tuple[str, ...] = ()  # metric families: the keys that are references (never bold, never ranked)


class Part(typing.NamedTuple):
    """A slot's component, typed: its registry entry and its config (`entry, cfg = part` unpacks it)."""

    entry: Entry
    config: Any

    def build(self, dims: Dims):
        return self.entry.cls(self.config, dims)


def require(module: str, extra: str, purpose: str):
    """Import an optional dependency, or fail in one line naming the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise ConfigError(f"{purpose} needs {module.split('.')[0]}, which does not import ({err}): "
                          f"pip install 'lam-zoo[{extra}]'") from None


def closest(name: str, choices) -> str:
    """`did you mean 'x'? available: a, b` for an unknown name."""
    choices = sorted(choices)
    # `aq_idm` means `aq` more than `pool_idm`: a name that extends a choice (or is cut from one) wins over spelling
    stems = sorted((c for c in choices if c and (name.startswith(c) or c.startswith(name))),
                   key=lambda c: difflib.SequenceMatcher(None, name, c).ratio(), reverse=True)
    match = stems[:1] or difflib.get_close_matches(name, choices, n=1, cutoff=0.5)
    hint = f"did you mean '{match[0]}'? " if match else ""
    return f"{hint}available: {', '.join(choices) or '(none)'}"


@functools.lru_cache(maxsize=256)
def _schema(config_cls: type) -> DictConfig:
    """A dataclass's OmegaConf schema, built once: merge copies it, and building it costs more than the merge."""
    return OmegaConf.structured(config_cls)


def typed_config(config_cls: type, node: Any, path: str):
    """Merge a YAML node into a dataclass; an unknown key or wrong type names its key path."""
    schema = _schema(config_cls)
    try:
        merged = OmegaConf.merge(schema, node if node is not None else {})
        return OmegaConf.to_object(merged)
    except MissingMandatoryValue as err:
        raise ConfigError(f"{path}.{err.full_key} is missing: set it") from None
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None) or getattr(err, "key", None) or "?"
        reason = str(err).splitlines()[0]
        hint = ""
        if isinstance(err, ConfigKeyError):  # the keys of the node the typo is in (base.scle: base's keys)
            hint = f" (valid keys: {', '.join(f.name for f in dataclasses.fields(_node_class(config_cls, key)))})"
        elif "type hint" in reason and "List" in reason and (given := re.match(r"Value '(.*)' \(str\)", reason)):
            hint = f": a list, write [{', '.join(v.strip() for v in given.group(1).split(','))}]"
        raise ConfigError(f"{path}.{key}: {reason}{hint}") from None


def _node_class(config_cls: type, key: str) -> type:
    """The dataclass that holds the last part of a dotted key (`base.scle` -> the `base` field's class)."""
    import typing

    cls = config_cls
    for part in str(key).split(".")[:-1]:
        hints = typing.get_type_hints(cls)
        found = [a for a in (hints.get(part), *typing.get_args(hints.get(part))) if dataclasses.is_dataclass(a)]
        if not found:
            break
        cls = found[0]
    return cls


class Registry:
    """Name -> component class for one slot. Duplicate names raise."""

    def __init__(self, slot: str, hint: str = ""):
        self.slot = slot
        self.hint = hint  # appended to an unknown name's error: how to add one
        self._entries: dict[str, Entry] = {}

    def register(self, name: str, config: type, keys: tuple[str, ...] = (), **facts):
        """`facts`: a metric family's Entry fields (deterministic, chance, higher, references, reference_keys)."""
        def wrap(cls):
            if name in self._entries:
                raise KeyError(f"{self.slot} '{name}' is already registered by {self._entries[name].cls.__qualname__}")
            doc = (cls.__doc__ or "").strip().splitlines()
            self._entries[name] = Entry(name, cls, config, doc[0] if doc else "", tuple(keys), **facts)
            return cls

        return wrap

    def get(self, name: str) -> Entry:
        if name not in self._entries:
            raise ConfigError(f"unknown {self.slot} '{name}': {closest(name, self._entries)}{self.hint}")
        return self._entries[name]

    def names(self, pattern: str = "*") -> list[str]:
        return sorted(n for n in self._entries if fnmatch.fnmatch(n, pattern))

    def __contains__(self, name: str) -> bool:
        return name in self._entries

    def config(self, node: Any, path: str) -> Part:
        """The typed config of the component a node names (`name` plus its own keys)."""
        node = OmegaConf.create(node) if not isinstance(node, DictConfig) else node.copy()
        if "name" not in node:
            raise ConfigError(f"{path}: missing 'name' (available {self.slot}s: {', '.join(self.names())})")
        entry = self.get(str(node.name))
        fields = {k: v for k, v in node.items() if k not in ("name", "scales")}
        return Part(entry, typed_config(entry.config, fields, path))

    def build(self, node: Any, dims: Dims, path: str | None = None):
        return self.config(node, path or self.slot).build(dims)


# A component slot's unknown name says how a user adds one (zoo/plugins.py loads them)
PLUGIN_HINT = ("; your own: ZOO_PLUGINS=my_module (my_module.py in the project folder registers it) and "
               "conf/{slot}/NAME.yaml, or `zoo new {slot} NAME`")
ENCODERS, PROCESSORS, ADAPTERS, IDMS, BOTTLENECKS, FDMS, DECODERS = (
    Registry(slot, PLUGIN_HINT.format(slot=slot))
    for slot in ("encoder", "processor", "adapter", "idm", "bottleneck", "fdm", "decoder"))

METRICS = Registry("metric family")  # zoo/metrics and zoo/planning register theirs

SLOTS: dict[str, Registry] = {
    r.slot: r for r in (ENCODERS, PROCESSORS, ADAPTERS, IDMS, BOTTLENECKS, FDMS, DECODERS)
}


def list_components(pattern: str = "*", slot: str | None = None) -> dict[str, dict[str, str]]:
    """Wildcard listing: {slot: {name: one-line doc}}."""
    import components  # noqa: F401  (registers everything)

    slots = [slot] if slot else list(SLOTS)
    for s in slots:
        if s not in SLOTS:
            raise ConfigError(f"unknown slot '{s}': {closest(s, SLOTS)}")
    return {s: {n: SLOTS[s].get(n).doc for n in SLOTS[s].names(pattern)} for s in slots}
