"""A user's own components and configs, from outside the installed package.

- Python: the modules named in $ZOO_PLUGINS (comma-separated, importable from the project folder, which goes on
  sys.path) and the `lam_zoo.plugins` entry points of installed packages are imported once per process, before any
  config is composed or model built; importing them registers their components (`@IDMS.register("my_idm", ...)`).
- Config: the project folder's `conf/` is searched after zoo's own, so `conf/idm/my_idm.yaml` is `idm=my_idm`
  (and a `conf/preset/*.yaml` a preset).
The project folder is `zoo.project_root()` (never $ZOO_HOME, which holds state only). Ray workers load the same,
since they compose configs the same way; on a cluster set ZOO_PLUGINS where `ray start` runs, as ZOO_HOME.
Every run records the modules loaded and their source (`recorded()`), so that it can be rebuilt from the store.
"""
from __future__ import annotations

import functools
import hashlib
import importlib
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path

from registry import ConfigError
from zoo import project_root

GROUP = "lam_zoo.plugins"
HOW = ("a component of your own is a module named in ZOO_PLUGINS (e.g. ZOO_PLUGINS=my_idm, my_idm.py in the project "
       "folder) plus conf/<slot>/NAME.yaml; `zoo new idm NAME` scaffolds one")
_loaded: dict[str, str] = {}  # module name -> the file it was imported from


def user_conf() -> Path | None:
    """The project's own config folder, searched after zoo's: `<project>/conf`."""
    folder = project_root() / "conf"
    return folder if folder.is_dir() else None


def names() -> list[str]:
    return [n.strip() for n in os.environ.get("ZOO_PLUGINS", "").split(",") if n.strip()]


def load() -> None:
    """Import every plugin module not imported yet (cheap after the first call)."""
    wanted = names()
    points = _entry_points()
    if not set(wanted) - set(_loaded) and not set(points) - set(_loaded):
        return
    root = str(project_root())
    if root not in sys.path:
        sys.path.append(root)  # after site-packages: a plugin never shadows an installed module
    for name in wanted:
        if name not in _loaded:
            try:
                module = importlib.import_module(name)
            except ImportError as err:
                raise ConfigError(f"ZOO_PLUGINS: cannot import '{name}' ({err}): put {name}.py in the project folder "
                                  f"({root}) or install the package that has it") from None
            _loaded[name] = getattr(module, "__file__", None) or ""
    for value, point in points.items():
        if value not in _loaded:
            module = point.load()
            _loaded[value] = getattr(sys.modules.get(value.split(":")[0]) or module, "__file__", None) or ""


@functools.cache
def _entry_points() -> dict:
    """Installed packages' plugins, read once per process: scanning every package's metadata takes ~30 ms, and load()
    runs before each composition (a package installed meanwhile counts from the next process on)."""
    return {ep.value: ep for ep in entry_points(group=GROUP)}


def recorded() -> dict[str, str]:
    """The loaded plugins' sources: {module name: its file's text}; a package records its __init__ only."""
    out = {}
    for name, file in sorted(_loaded.items()):
        path = Path(file) if file else None
        out[name] = path.read_text(errors="replace") if path and path.is_file() else ""
    return out


def digest(sources: dict[str, str]) -> str:
    """One hash of every plugin's name and source: two runs with the same hash built the same components."""
    text = "\n".join(f"{name}\n{src}" for name, src in sorted(sources.items()))
    return hashlib.sha256(text.encode()).hexdigest()[:16]
