"""Checkpoints: safetensors for tensors (never unpickled), JSON for the rest; every write is atomic.

A run directory holds `step-XXXXXXX/` folders and a `latest` file naming the newest complete one:
  model.safetensors   the LAM's weights (the frozen encoder is rebuilt from the config, not saved)
  optim.safetensors   optimizer tensors, keyed `<param index>.<name>`
  state.json          step, optimizer param groups, the resolved config, the MLflow run id
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from registry import ConfigError


class CheckpointError(ValueError):
    pass


def _model_state(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items() if not k.startswith("encoder.")}


def save(run_dir: Path, model, optimizer, step: int, state: dict, keep: int = 2) -> Path:
    """Write step-<step>/ via a temp folder and rename, then point `latest` at it, then prune old ones."""
    run_dir.mkdir(parents=True, exist_ok=True)
    final = run_dir / f"step-{step:07d}"
    tmp = run_dir / f".tmp-{final.name}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    save_file(_model_state(model), str(tmp / "model.safetensors"))
    opt = optimizer.state_dict()
    tensors, per_param = {}, {}
    for idx, param_state in opt["state"].items():
        per_param[str(idx)] = {}
        for name, value in param_state.items():
            if torch.is_tensor(value):
                tensors[f"{idx}.{name}"] = value.detach().contiguous().cpu()
            else:
                per_param[str(idx)][name] = value
    save_file(tensors, str(tmp / "optim.safetensors"))
    meta = {**state, "step": step, "param_groups": opt["param_groups"], "optim_scalars": per_param}
    (tmp / "state.json").write_text(json.dumps(meta, indent=1, default=str))
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    pointer = run_dir / f".latest-{os.getpid()}"
    pointer.write_text(final.name)
    os.replace(pointer, run_dir / "latest")
    for old in sorted(run_dir.glob("step-*"))[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def latest(run_dir: Path) -> Path | None:
    pointer = run_dir / "latest"
    if not pointer.exists():
        return None
    path = run_dir / pointer.read_text().strip()
    return path if (path / "state.json").exists() else None


def resolve(path: str | Path) -> Path:
    """A checkpoint folder, or a run directory (its latest checkpoint)."""
    path = Path(path).expanduser()
    if (path / "state.json").exists():
        return path
    found = latest(path) if path.is_dir() else None
    if found is None:
        raise CheckpointError(f"{path}: no checkpoint here (expected state.json or a run directory with 'latest')")
    return found


def read_state(path: Path) -> dict:
    try:
        return json.loads((path / "state.json").read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise CheckpointError(f"{path / 'state.json'}: unreadable checkpoint state ({err}); delete it to start over")


def load_weights(path: Path) -> dict[str, torch.Tensor]:
    try:
        return load_file(str(path / "model.safetensors"))
    except (OSError, SafetensorError) as err:
        raise CheckpointError(f"{path / 'model.safetensors'}: corrupt or missing weights ({err})") from None


def load(path: Path, model, optimizer=None) -> dict:
    """Restore weights (and optimizer) in place; returns the state.json contents."""
    state = read_state(path)
    missing, unexpected = model.load_state_dict(load_weights(path), strict=False)
    missing = [k for k in missing if not k.startswith("encoder.")]
    if missing or unexpected:
        raise CheckpointError(f"{path}: weights do not fit this model (missing {missing[:3]}, unexpected "
                              f"{unexpected[:3]}); was it trained with another config?")
    if optimizer is not None:
        tensors = load_file(str(path / "optim.safetensors"))
        opt_state: dict = {int(i): dict(scalars) for i, scalars in state["optim_scalars"].items()}
        for key, value in tensors.items():
            idx, name = key.split(".", 1)
            opt_state.setdefault(int(idx), {})[name] = value
        optimizer.load_state_dict({"state": opt_state, "param_groups": state["param_groups"]})
    return state


def init_parts(model, path: str | Path, parts) -> None:
    """Initialise some parts (adapter, idm, fdm, decoder, processor) from a checkpoint, e.g. for freezing."""
    weights = load_weights(resolve(path))
    for part in parts:
        prefixes = (f"{part}.", "bottleneck.") if part == "idm" else (f"{part}.",)
        sub = {k: v for k, v in weights.items() if k.startswith(prefixes)}
        if not sub:
            raise ConfigError(f"train.init_from={path}: the checkpoint has no '{part}' weights")
        _, unexpected = model.load_state_dict(sub, strict=False)
        if unexpected:
            raise ConfigError(f"train.init_from={path}: '{part}' weights do not fit ({unexpected[:3]})")
