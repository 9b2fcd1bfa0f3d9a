"""Checkpoints: safetensors for tensors (never unpickled), JSON for the rest; every write is atomic.

A run directory holds `step-XXXXXXX/` folders and a `latest` file naming the newest complete one:
  model.safetensors   the LAM's weights (the frozen encoder is rebuilt from the config, not saved)
  optim.safetensors   optimizer tensors, keyed `<param index>.<name>`
  state.json          step, optimizer param groups, the resolved config, the MLflow run id
`latest(run_dir)` is the newest checkpoint that is intact (all three files whole), whatever `latest` says, and
retention never deletes an intact checkpoint while a newer one is broken. `owner.json` holds the MLflow run id and
store from the moment the run is created, so a kill before the first checkpoint still resumes into the same run, and
a run dir left by another store (or a deleted one) is recognised as not this run's.
"""
from __future__ import annotations

import json
import logging
import os
import shutil
import struct
from pathlib import Path

import torch
from filelock import FileLock, Timeout
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from registry import ConfigError
from zoo.atomic import atomic_write, fsync_tree, replace
from zoo.faults import fault
from zoo.store.runs import CHECKPOINT_ARTIFACT
from zoo.store.tags import Tag
from zoo.store.uri import check_server, resolve_uri

log = logging.getLogger("zoo.checkpoint")
FILES = ("model.safetensors", "optim.safetensors", "state.json")
OWNER = "owner.json"  # the MLflow run and store a run dir caches


class CheckpointError(ValueError):
    pass


def broken(path: Path) -> str | None:
    """Why a checkpoint folder cannot be loaded in full, or None when it is intact (cheap: headers and sizes)."""
    for name in FILES:
        if not (path / name).is_file():
            return f"{name} is missing"
    try:
        json.loads((path / "state.json").read_text())["step"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        return f"state.json is unreadable ({type(err).__name__})"
    for name in FILES[:2]:  # safetensors: 8-byte header size, JSON header, then the tensors' bytes
        file = path / name
        try:
            total = file.stat().st_size
            with open(file, "rb") as f:
                (size,) = struct.unpack("<Q", f.read(8))
                if size > total - 8:
                    return f"{name} is truncated or not a safetensors file"
                header = json.loads(f.read(size))
            end = max((t["data_offsets"][1] for k, t in header.items() if k != "__metadata__"), default=0)
            if total < 8 + size + end:
                return f"{name} is truncated"
        except (OSError, ValueError, KeyError, TypeError, struct.error) as err:
            return f"{name} is unreadable ({type(err).__name__})"
    return None


def _model_state(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items() if not k.startswith("encoder.")}


def save(run_dir: Path, model, optimizer, step: int, state: dict, keep: int = 2) -> Path:
    """Write step-<step>/ via a temp folder and rename, then point `latest` at it, then prune old ones."""
    run_dir.mkdir(parents=True, exist_ok=True)
    final = run_dir / f"step-{step:07d}"
    tmp = run_dir / f".tmp-{final.name}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        _write_folder(tmp, model, optimizer, step, state)
        shutil.rmtree(final, ignore_errors=True)
        replace(tmp, final)
    except BaseException:  # a full disk or an error: no temp folder left to fill the disk further
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    fault("checkpoint_before_latest", run_dir / "latest")
    atomic_write(run_dir / "latest", final.name)
    prune(run_dir, keep)
    return final


def _write_folder(tmp: Path, model, optimizer, step: int, state: dict) -> None:
    """The three files of a checkpoint, fsynced, so the folder is whole before it is renamed into place."""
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
    fsync_tree(tmp)


def prune(run_dir: Path, keep: int) -> None:
    """Keep the `keep` newest intact checkpoints and any broken ones newer than them; delete the older ones."""
    steps = sorted(run_dir.glob("step-*"), reverse=True)
    intact = [p for p in steps if broken(p) is None][:keep]
    if len(intact) < keep:
        return
    for old in steps:
        if old.name < intact[-1].name:
            shutil.rmtree(old, ignore_errors=True)


def latest(run_dir: Path) -> Path | None:
    """The newest intact checkpoint (saying which newer ones it skipped and why); None when there is none.
    Raises CheckpointError when checkpoints exist but none is intact, rather than starting over silently."""
    steps = sorted(Path(run_dir).glob("step-*"), reverse=True)
    for path in steps:
        reason = broken(path)
        if reason is None:
            return path
        log.warning("checkpoint %s skipped: %s", path, reason)
    if steps:
        raise CheckpointError(f"{run_dir}: no checkpoint loads in full ({steps[0].name}: {broken(steps[0])}); "
                              "delete the folder to start over")
    return None


def owner(run_dir: Path) -> dict:
    """The run a run dir belongs to: {"run_id", "store"} (the MLflow store's URI; None when it was not recorded)."""
    try:
        found = json.loads((Path(run_dir) / OWNER).read_text())
        return {"run_id": found.get("run_id"), "store": found.get("store")}
    except (OSError, ValueError, AttributeError):
        return {"run_id": None, "store": None}


def set_owner(run_dir: Path, run_id: str, store: str | None) -> None:
    """Record that run_dir caches `run_id` of `store`: its checkpoints resume that run and no other."""
    atomic_write(Path(run_dir) / OWNER, json.dumps({"run_id": run_id, "store": store}))


def clear(run_dir: Path) -> None:
    """Forget what a run dir caches (checkpoints, owner), keeping its lock: the next run starts afresh in it."""
    for path in Path(run_dir).glob("step-*"):
        shutil.rmtree(path, ignore_errors=True)
    for name in ("latest", OWNER):
        (Path(run_dir) / name).unlink(missing_ok=True)


def lock(run_dir: Path) -> FileLock:
    """Held while a process trains in run_dir; a second process fails in one line naming the holder."""
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    held = FileLock(str(Path(run_dir) / ".lock"))
    try:
        held.acquire(timeout=0)
    except Timeout:
        holder = (Path(run_dir) / ".lock.pid").read_text().strip() if (Path(run_dir) / ".lock.pid").exists() else "?"
        raise CheckpointError(f"{run_dir} is in use by another training process (PID {holder}): wait for it, or "
                              "give this run its own train.run_dir") from None
    # Not atomic on purpose: only a second process's error message reads it, and a temp file beside it could vanish
    # under Tune while it copies a trial's folder (the run dir of a sweep trial is inside it).
    (Path(run_dir) / ".lock.pid").write_text(str(os.getpid()))
    return held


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
        try:
            tensors = load_file(str(path / "optim.safetensors"))
        except (OSError, SafetensorError) as err:
            raise CheckpointError(f"{path / 'optim.safetensors'}: corrupt or missing optimizer state ({err}); "
                                  "delete this checkpoint folder to resume from the one before") from None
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


def fetch_checkpoint(run_id: str, uri: str | None) -> Path:
    """A run's final checkpoint folder: its own run dir when this machine has it intact (the fast path), else the
    `checkpoint/` artifact downloaded from the store into .cache/downloads/<run id> (any machine, any store)."""
    import mlflow
    from mlflow.exceptions import MlflowException

    from zoo import cache_dir

    uri = resolve_uri(uri)
    check_server(uri)
    client = mlflow.MlflowClient(tracking_uri=uri)
    try:
        run = client.get_run(run_id)
    except MlflowException:
        raise ConfigError(f"runs:/{run_id}: no such run in {uri}; check the id, or pass --tracking-uri") from None
    local = run.data.tags.get(Tag.RUN_DIR)
    if local and Path(local).is_dir():
        found = latest(Path(local))
        if found is not None and read_state(found).get("run_id") in (run_id, None):  # None: a trial's
            return found
    folder = cache_dir("downloads", run_id)
    if broken(folder / CHECKPOINT_ARTIFACT) is None:
        return folder / CHECKPOINT_ARTIFACT
    if not any(a.path == CHECKPOINT_ARTIFACT for a in client.list_artifacts(run_id)):
        raise ConfigError(f"runs:/{run_id} has no {CHECKPOINT_ARTIFACT} artifact (it has not finished, or an older "
                          "zoo logged it) and its run dir is not on this machine; pass a checkpoint folder instead")
    folder.mkdir(parents=True, exist_ok=True)
    path = Path(client.download_artifacts(run_id, CHECKPOINT_ARTIFACT, str(folder)))
    reason = broken(path)
    if reason:
        raise ConfigError(f"runs:/{run_id}: the downloaded checkpoint is incomplete ({reason}); delete {folder} and "
                          "retry")
    return path
