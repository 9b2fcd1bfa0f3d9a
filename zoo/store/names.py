"""The one home of the trial-name format: a trial's run is named by its grid point, `fdm=at seed=1`.

Sweeps write names here (grid points, sampled search points) and tables, claims and the UI read them back here.
"""
from __future__ import annotations

import json
import re
from typing import Any

PARAM = re.compile(r"(\S+?)=(.+?)(?=\s+\S+?=|$)")  # "fdm=at loss.lambda_v=0.1 seed=1" -> key/value pairs


def value_text(value: Any) -> str:
    """A value as a name and an override spell it: lists and mappings as JSON, the rest as str."""
    return json.dumps(value) if isinstance(value, (list, dict)) else str(value)


def grid_name(labels: list[tuple[str, Any]]) -> str:
    """`[("fdm", "at"), ("seed", 1)]` -> `fdm=at seed=1`."""
    return " ".join(f"{key}={value_text(value)}" for key, value in labels)


def search_name(point: dict[str, Any]) -> str:
    """A sampled search point by its keys' last parts: `{"loss.lambda_g": 0.0123}` -> `lambda_g=0.0123`."""
    return " ".join(f"{k.split('.')[-1]}={v:.4g}" if isinstance(v, float) else f"{k.split('.')[-1]}={v}"
                    for k, v in point.items())


def trial_params(name: str) -> dict[str, str]:
    """The grid point a trial's run name spells out, seed included."""
    return dict(PARAM.findall(name))


def row_label(name: str, keys: list[str] | None = None) -> str:
    """A trial's configuration without its seed: 'fdm=at seed=1' -> 'fdm=at' (only `keys`, when given)."""
    params = {k: v for k, v in trial_params(name).items() if k != "seed" and (not keys or k in keys)}
    return " ".join(f"{k}={v}" for k, v in params.items()) or "(base)"
