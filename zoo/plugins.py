"""A user's own components and configs, from outside the installed package.

- Python: the modules named in $ZOO_PLUGINS (comma-separated, importable from the project folder, which goes on
  sys.path) and the `lam_zoo.plugins` entry points of installed packages are imported once per process, before any
  config is composed; importing them registers their components (`@IDMS.register("my_idm", config=...)`).
- Config: the project folder's `conf/` is searched after zoo's own, so `conf/idm/my_idm.yaml` is `idm=my_idm`
  (and a `conf/preset/*.yaml` a preset).
Ray workers load the same, since they compose configs the same way; on a cluster set ZOO_PLUGINS where `ray start`
runs, as ZOO_HOME.
"""
from __future__ import annotations

import importlib
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path

from registry import ConfigError
from zoo import state_root

GROUP = "lam_zoo.plugins"
_loaded: set[str] = set()


def user_conf() -> Path | None:
    """The project's own config folder, searched after zoo's: `<project>/conf`."""
    folder = state_root() / "conf"
    return folder if folder.is_dir() else None


def load() -> None:
    """Import every plugin module not imported yet (cheap after the first call)."""
    names = [n.strip() for n in os.environ.get("ZOO_PLUGINS", "").split(",") if n.strip()]
    points = {ep.value: ep for ep in entry_points(group=GROUP)}
    if not set(names) - _loaded and not set(points) - _loaded:
        return
    root = str(state_root())
    if root not in sys.path:
        sys.path.append(root)  # after site-packages: a plugin never shadows an installed module
    for name in names:
        if name not in _loaded:
            try:
                importlib.import_module(name)
            except ImportError as err:
                raise ConfigError(f"ZOO_PLUGINS: cannot import '{name}' ({err}): put {name}.py in the project folder "
                                  f"({root}) or install the package that has it") from None
            _loaded.add(name)
    for value, point in points.items():
        if value not in _loaded:
            point.load()
            _loaded.add(value)
