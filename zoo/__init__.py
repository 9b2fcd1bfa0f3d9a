"""LAM Zoo: run and compare ablations of latent action models."""
import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
CONF_DIR = PACKAGE_DIR / "conf"
SHIPPED_SWEEPS = PACKAGE_DIR / "sweeps"  # the paper's sweeps, installed with the package


def project_root() -> Path:
    """The user's project: the nearest folder up from the working directory with a pyproject.toml or .git, else the
    working directory. Plugins, `conf/` and `sweeps/` are found here, whatever ZOO_HOME says (it holds state only).
    A Ray worker runs in a trial folder: the driver hands it its project as ZOO_PROJECT."""
    if os.environ.get("ZOO_PROJECT"):
        return Path(os.environ["ZOO_PROJECT"]).resolve()
    cwd = Path.cwd().resolve()
    return next((d for d in (cwd, *cwd.parents) if (d / "pyproject.toml").is_file() or (d / ".git").exists()), cwd)


def state_root() -> Path:
    """Where the MLflow store, caches and reports go: $ZOO_HOME, else the project folder (`project_root`). Never
    inside site-packages."""
    home = os.environ.get("ZOO_HOME")
    root = Path(home).expanduser().resolve() if home else project_root()
    if {"site-packages", "dist-packages"} & set(root.parts):
        from registry import ConfigError

        raise ConfigError(f"the state folder {root} is inside an installed package: run zoo from your project "
                          "folder, or set ZOO_HOME to where runs and caches should go")
    return root


def cache_dir(*parts: str) -> Path:
    """A folder under <state root>/.cache, e.g. cache_dir('features')."""
    return state_root().joinpath(".cache", *parts)
