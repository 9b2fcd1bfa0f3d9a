"""Compose the config with Hydra and turn it into components: `load_config` -> `build_lam`."""
from __future__ import annotations

from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from components.lam import LAM
from components.losses import LossConfig
from registry import SLOTS, ConfigError, Dims, closest, typed_config
from zoo import CONF_DIR

MODEL_SLOTS = ("encoder", "processor", "adapter", "idm", "bottleneck", "fdm", "decoder")


def groups(group: str) -> list[str]:
    """The YAML options of a config group, e.g. groups('preset')."""
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def _normalise(override: str) -> str:
    """`idm.hidden=64` may add a key the YAML does not list; the component's typed config validates it later."""
    key = override.split("=", 1)[0]
    if "=" in override and "." in key and key[0] not in "+~" and key.split(".", 1)[0] in MODEL_SLOTS:
        return "++" + override
    return override


def _explain(err: Exception, overrides: list[str]) -> ConfigError:
    """Hydra's multi-line errors -> one line naming the key and a close match."""
    text = str(err).strip().splitlines()[0]
    for override in overrides:
        key = override.lstrip("+~").split("=", 1)[0]
        value = override.split("=", 1)[1] if "=" in override else ""
        if "." not in key and (CONF_DIR / key).is_dir() and value not in groups(key):
            return ConfigError(f"unknown {key} '{value}': {closest(value, groups(key))}")
        if key and key in text:
            parent = key.rsplit(".", 1)[0] if "." in key else ""
            return ConfigError(f"unknown config key '{key}' ({text}); check the spelling or see `zoo list`"
                               if not parent else f"{key}: {text}")
    return ConfigError(text)


def load_config(overrides: list[str] | tuple[str, ...] = (), config_name: str = "config") -> DictConfig:
    """The resolved config for hydra-style overrides like ['preset=baseline', 'scale=tiny', 'idm=aq']."""
    overrides = [_normalise(o) for o in overrides]
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            cfg = compose(config_name, overrides=overrides)
    except (HydraException, OmegaConfBaseException) as err:
        raise _explain(err, overrides) from None
    OmegaConf.resolve(cfg)
    validate(cfg)
    return cfg


def validate(cfg: DictConfig) -> None:
    """Fail at config time, naming the key path, for anything the components would reject later."""
    dims(cfg)
    loss_config(cfg)
    for slot in MODEL_SLOTS:
        SLOTS[slot].config(component_node(cfg, slot), slot)


def dims(cfg: DictConfig) -> Dims:
    return typed_config(Dims, cfg.dims, "dims")


def loss_config(cfg: DictConfig) -> LossConfig:
    try:
        return typed_config(LossConfig, cfg.loss, "loss")
    except ValueError as err:
        raise ConfigError(str(err)) from None


def component_node(cfg: DictConfig, slot: str) -> DictConfig:
    """A slot's node with its scale's sizes applied: dataclass defaults <- scales[scale] <- explicit keys."""
    node = OmegaConf.to_container(cfg[slot], resolve=True)
    sized = (node.pop("scales", None) or {}).get(cfg.scale) or {}
    return OmegaConf.merge(sized, node)


def build_lam(cfg: DictConfig) -> LAM:
    """The model a config describes."""
    return LAM({slot: component_node(cfg, slot) for slot in MODEL_SLOTS}, dims(cfg))


def preset_names() -> list[str]:
    return groups("preset")

