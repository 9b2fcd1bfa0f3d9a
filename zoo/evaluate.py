"""Evaluation of a trained model: the metric families of `eval.metrics` on held-out windows, logged as they finish,
the probe on another dataset, and a trained model loaded from a run or checkpoint (`zoo eval`, `zoo plan`)."""
from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from pathlib import Path

import torch

from components.lam import LAM
from registry import ConfigError
from zoo import checkpoint
from zoo.checkpoint import fetch_checkpoint
from zoo.config import RunConfig, build_lam, load_config, stored_config
from zoo.data.feature_data import FeatureData
from zoo.devices import pick_device
from zoo.store.runs import run_reference
from zoo.store.tracker import MlflowTracker, Tracker

log = logging.getLogger("zoo.evaluate")


def locate(target: str, tracker: MlflowTracker) -> tuple[Path, str | None]:
    """A checkpoint or run directory on disk, or a run (`runs:/<id>` or a bare id): its run dir when this machine
    has it, else its checkpoint artifact, downloaded."""
    path = Path(target).expanduser()
    if path.exists():
        found = checkpoint.resolve(path)
        return found, checkpoint.read_state(found).get("run_id")
    run_id = run_reference(target)
    if run_id is None:
        raise ConfigError(f"'{target}' is neither a checkpoint path nor a run (runs:/<id> or a 32-hex id)")
    return fetch_checkpoint(run_id, tracker.uri), run_id


def load_trained(target: str, tracker: MlflowTracker, verb: str):
    """A trained LAM on its device, logging into its own run (or a new `<verb> <checkpoint>` run when it has none).
    Returns (lam, its run config, checkpoint state, checkpoint path, run id or None, device)."""
    path, run_id = locate(target, tracker)
    state = checkpoint.read_state(path)
    run = stored_config(state["config"])
    device = pick_device(run.device)
    lam = build_lam(run)
    checkpoint.load(path, lam)
    # Frozen as in training: a frozen weight takes other kernels (matmul folds when no operand requires grad), so
    # re-evaluating it unfrozen moved the probe by 1e-5; and `eff` counts the frozen parameters
    lam.freeze(run.train.freeze)
    lam.to(device)
    if run_id:
        tracker.attach(run_id)
    else:
        tracker.start(run, f"{verb} {path.parent.name}/{path.name}")
    return lam, run, state, path, run_id, device


def final_metrics(lam: LAM, data: FeatureData, run: RunConfig, device: torch.device,
                  tracker: Tracker) -> dict[str, float]:
    """The metric families `eval.metrics` names (docs/design.md section 4) on held-out windows, each logged at the last
    step as soon as it is done (planning takes minutes; what came before it is kept if it fails)."""
    if not run.eval.metrics:
        return {}
    from zoo.metrics import EvalInputs, evaluate

    step = run.train.steps
    test, n = data.splits.test, run.eval.windows
    test_idx, train_idx = data.spread("test", n), data.spread("train", n)

    def log_family(name, result):
        for note in result.notes:
            log.info("eval: %s", note)
        tracker.metrics(result.values, step)
        for fig, png in result.figures.items():
            tracker.figure(fig, png)

    inputs = EvalInputs(
        lam,
        feats_train=data.batch("train", train_idx),
        feats_test=data.batch("test", test_idx),
        actions_test=None if test.actions is None else torch.as_tensor(test.actions[test_idx]),
        labels_test=None if test.action_labels is None else torch.as_tensor(test.action_labels[test_idx]),
        episodes_test=test.episode[test_idx],
        run_config=run,
        device=device,
    )
    values, _, notes = evaluate(inputs, list(run.eval.metrics), run.eval.families, on_family=log_family)
    if notes:
        tracker.text("eval_notes.txt", "\n".join(notes))
    if run.eval.probe_data and "probe" in run.eval.metrics:
        values.update(probe_elsewhere(lam, run, str(run.eval.probe_data), device, tracker))
    return values


def probe_elsewhere(lam: LAM, run: RunConfig, name: str, device: torch.device, tracker: Tracker) -> dict[str, float]:
    """The linear probe on another dataset's held-out windows, never seen in training (paper App. B.1), logged as
    probe/<name>/...."""
    values = {k.replace("probe/", f"probe/{name}/"): v for k, v in probe_on_data(lam, run, name, device).items()}
    tracker.metrics(values, run.train.steps)
    return values


def probe_on_data(lam: LAM, run: RunConfig, name: str, device: torch.device,
                  data_overrides: Sequence[str] = ()) -> dict[str, float]:
    """The probe family's values (probe/r2, its random IDM's, raw Δf's) on dataset `name` at the run's scale;
    `data_overrides` e.g. ["data.action=delta"]."""
    from zoo.metrics import EvalInputs, evaluate

    other = load_config([f"data={name}", f"scale={run.scale}", *data_overrides]).data
    other = dataclasses.replace(other, image_size=run.data.image_size)  # the frozen encoder fixes the resolution
    data = FeatureData(other, run.dims.frames, run.seed, lam.encoder)
    test = data.splits.test
    if test.actions is None:
        raise ConfigError(f"eval.probe_data={name}: that dataset has no actions to probe")
    test_idx = data.spread("test", run.eval.windows)
    inputs = EvalInputs(lam, data.batch("test", test_idx), data.batch("train", data.spread("train", run.eval.windows)),
                        torch.as_tensor(test.actions[test_idx]), episodes_test=test.episode[test_idx], device=device)
    values, _, _ = evaluate(inputs, ["probe"], {"probe": run.eval.families.get("probe")})
    return values
