'''`zoo new SLOT NAME`: a component of your own, in the project folder, that trains on the first try.

It writes NAME.py (a typed config and the module, registered under NAME) and conf/SLOT/NAME.yaml (its sizes per
scale), then prints the commands that use it. Nothing in the installed package changes (zoo/plugins.py loads it).
'''
from __future__ import annotations

import keyword
from pathlib import Path

from registry import SLOTS, ConfigError, closest

IDM = '''"""{name}: my IDM. The first docstring line of the class is what `zoo list idm` shows."""
import dataclasses

import torch
from torch import nn

from registry import IDMS, Dims


@dataclasses.dataclass
class {cls}Config:
    hidden: int = 256  # defaults are the paper scale; conf/idm/{name}.yaml sets them per scale


@IDMS.register("{name}", config={cls}Config)
class {cls}(nn.Module):
    """An MLP on the flattened state difference (edit me)."""

    def __init__(self, cfg: {cls}Config, dims: Dims):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(dims.patches * dims.state, cfg.hidden), nn.SiLU(),
                                 nn.Linear(cfg.hidden, dims.latent))

    def forward(self, s_prev: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        # s_prev, s_next: (B, T', P, ds) states of consecutive frames -> z: (B, T', dz), one latent per transition
        return self.net((s_next - s_prev).flatten(2))
'''

FDM = '''"""{name}: my FDM. The first docstring line of the class is what `zoo list fdm` shows."""
import dataclasses

import torch
from torch import nn

from registry import FDMS, Dims


@dataclasses.dataclass
class {cls}Config:
    hidden: int = 256  # defaults are the paper scale; conf/fdm/{name}.yaml sets them per scale


@FDMS.register("{name}", config={cls}Config)
class {cls}(nn.Module):
    """Per-patch MLP on [s_t, z_t] (edit me); no temporal context, so it is causal."""

    def __init__(self, cfg: {cls}Config, dims: Dims):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(dims.state + dims.latent, cfg.hidden), nn.SiLU(),
                                 nn.Linear(cfg.hidden, dims.state))

    def forward(self, s: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        # s: (B, T', P, ds), z: (B, T', dz) -> the residual ds_hat (B, T', P, ds); step t may use only steps <= t
        z = z[:, :, None].expand(-1, -1, s.shape[2], -1)
        return self.net(torch.cat([s, z], dim=-1))

    def step(self, s: torch.Tensor, z: torch.Tensor, cache=None):
        """One rollout frame: s (B, P, ds), z (B, dz) -> (ds_hat (B, P, ds), cache)."""
        return self.forward(s[:, None], z[:, None])[:, 0], None
'''

YAML = '''# @package {slot}
# `{slot}={name}` on the command line or in a sweep's grid; keys here are {cls}Config's, per scale under scales:
name: {name}
scales:
  tiny: {{hidden: 16}}
  cpu: {{hidden: 128}}
'''

TEMPLATES = {"idm": IDM, "fdm": FDM}


def check(slot: str, name: str) -> None:
    if slot not in TEMPLATES:
        other = f" ({slot} components: see components/__init__.py for the contract)" if slot in SLOTS else ""
        raise ConfigError(f"zoo new {slot}: no template for this slot{other}: {closest(slot, TEMPLATES)}")
    if not name.isidentifier() or keyword.iskeyword(name):
        raise ConfigError(f"zoo new {slot} {name!r}: the name is a Python module name too: letters, digits, _")
    import components  # noqa: F401  (so a clash with a shipped component is caught)

    if name in SLOTS[slot]:
        raise ConfigError(f"zoo new {slot} {name}: zoo already has a {slot} '{name}': pick another name")


def write(slot: str, name: str, root: Path) -> list[Path]:
    """NAME.py and conf/SLOT/NAME.yaml under `root`; refuses to overwrite either."""
    check(slot, name)
    cls = "".join(part.capitalize() for part in name.split("_") if part) or name
    module, yaml = root / f"{name}.py", root / "conf" / slot / f"{name}.yaml"
    for path in (module, yaml):
        if path.exists():
            raise ConfigError(f"zoo new {slot} {name}: {path} exists; move it aside or pick another name")
    yaml.parent.mkdir(parents=True, exist_ok=True)
    module.write_text(TEMPLATES[slot].format(name=name, cls=cls))
    yaml.write_text(YAML.format(slot=slot, name=name, cls=cls))
    return [module, yaml]
