"""The paper's evaluation metrics (docs/design.md section 4): one module per metric family, registered in
`registry.METRICS` with its typed config and the keys it logs; `evaluate` runs the families `eval.metrics` names.

    probe.py        probe       probe/mse, probe/mse_std, probe/r2, probe/r2_std, and the references
                                probe/r2_random_idm, probe/r2_delta_f
    utilization.py  util        util/U@h, util/E_action@h, util/E_constant@h
    rollout.py      rollout     rollout/mse@k, rollout/mse@k_std, tf/mse, tf/mse_std
    spectrum.py     spectrum    spectrum/rankme, spectrum/rankme_random_idm, spectrum.png
    efficiency.py   eff         eff/params_trainable, eff/params_frozen, eff/gflops_per_frame (+ _encoder, _lam),
                                eff/peak_mem_mb, eff/frames_per_s
    attention.py    attention   attention.png
    umap.py         umap        umap.png
    ssim.py         ssim        video/ssim@k (pixel decoders only)
    planning.py     planning    planning/* (the protocol is zoo/planning)

A family is a function (EvalInputs, its config) -> FamilyResult; its config is read from `eval.<family>`. A new
family is one module in this package (imported by `load_families`) that registers itself. Every metric function
takes tensors or arrays (never the global config) and returns {MLflow metric key: float}; figures are PNG bytes.
"""
from __future__ import annotations

import fnmatch
import importlib
import pkgutil
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch

from registry import METRICS, ConfigError, typed_config
from zoo.analysis.facts import MetricFacts
from zoo.metrics.family import EvalInputs, FamilyResult, infer_latents
from zoo.store.keys import metric_key

__all__ = ["FACTS", "EvalInputs", "FamilyResult", "chance_of", "evaluate", "family_config", "higher_is_better", "infer_latents",
           "is_deterministic", "is_reference", "load_families", "metric_key", "produces", "references"]


def load_families() -> list[str]:
    """Import every module that registers a family; the registered names."""
    for module in pkgutil.iter_modules(__path__):
        importlib.import_module(f"{__name__}.{module.name}")
    return METRICS.names()


def family_config(name: str, node: Any = None):
    """A family's typed config from its `eval.<name>` node (None: the defaults; a typed config: itself); unknown
    names get did-you-mean."""
    load_families()
    entry = METRICS.get(name)
    if isinstance(node, entry.config):  # typed already (zoo.config.EvalConfig.families)
        return entry, node
    try:
        return entry, typed_config(entry.config, node, f"eval.{name}")
    except ConfigError:
        raise
    except ValueError as err:  # a family config's own check (__post_init__)
        raise ConfigError(str(err)) from None


def produces(families: Sequence[str], key: str) -> bool:
    """Whether one of these families logs the metric `key` (`util/U@8` or MLflow's `util/U_8`)."""
    load_families()
    return any(fnmatch.fnmatch(key, pattern) or fnmatch.fnmatch(key, pattern.replace("@", "_"))
               for name in families if name in METRICS for pattern in METRICS.get(name).keys)


def chance_of(key: str):
    """The chance reference of a metric (`util/U@8` or `util/U_8`), from its family's registry entry; None if none."""
    load_families()
    key = key.replace("@", "_")
    for name in METRICS.names():
        rule = METRICS.get(name).chance
        found = rule(key) if rule is not None else None
        if found is not None:
            return found
    return None


def _declaring(fact: str) -> list:
    load_families()
    return [getattr(METRICS.get(name), fact) for name in METRICS.names()]


def higher_is_better(key: str) -> bool:
    """Whether a larger value of this metric is better (its family declares it); losses and errors: lower."""
    key = metric_key(key)
    return any(fnmatch.fnmatch(key, pattern) for patterns in _declaring("higher") for pattern in patterns)


def is_reference(key: str) -> bool:
    """Whether a metric is a reference (chance, a ceiling) for another, never ranked or bold in a table."""
    key = metric_key(key)
    return any(fnmatch.fnmatch(key, pattern) for patterns in _declaring("reference_keys") for pattern in patterns)


def references(key: str) -> tuple[str, ...]:
    """The references a table shows beside this metric (as its family names them), e.g. probe/r2's random IDM."""
    for rule in _declaring("references"):
        found = rule(key) if rule is not None else ()
        if found:
            return tuple(found)
    return ()


def is_deterministic(key: str) -> bool:
    """Whether a metric is equal on every seed by construction (its family declares it: params, FLOPs)."""
    load_families()
    key = key.replace("@", "_")
    return any(fnmatch.fnmatch(key, pattern) for name in METRICS.names() for pattern in METRICS.get(name).deterministic)


ALL_FAMILIES = ("probe", "util", "rollout", "spectrum", "eff", "attention", "umap", "ssim")


def evaluate(inputs: EvalInputs, metrics: Sequence[str] = ALL_FAMILIES, configs: Mapping[str, Any] | None = None,
             on_family: Callable[[str, FamilyResult], None] | None = None,
             ) -> tuple[dict[str, float], dict[str, bytes], list[str]]:
    """Run the chosen metric families on a model's held-out windows: (metrics, figures, notes).

    inputs     the model and its windows (EvalInputs; each field's meaning below). The model is moved to
               `inputs.device`, evaluated in eval mode under no_grad, its train/eval mode restored afterwards.
    metrics    registered family names (`zoo list metrics`), run in this order.
    configs    {family: its config node or typed config} (default: each family's defaults), e.g.
               {"util": {"horizons": [1, 4]}}.
    on_family  called with (name, result) after each family, e.g. to log what is done before the next starts.

    EvalInputs' fields:
    feats_train    (N,T,P,D) float features of training windows: their mean latent is the constant action c of
                   the utilization baseline (only needed for "util").
    feats_test     (N,T,P,D) float features of held-out windows; keep N moderate (the paper uses 1000); they are
                   processed in chunks of `chunk` windows on the device.
    actions_test   (N,T-1,A) true actions scaled to [-1, 1], or None (then no probe, with a note).
    labels_test    (N,T-1) int true discrete actions for the UMAP colours, or None (then no UMAP, with a note).
    episodes_test  (N,) the episode of each test window: the probe's 80/20 split keeps episodes whole (default:
                   each window its own episode, right only for windows that share no frames).
    frames_test    optional (N,T,3,H,W) uint8 frames of the test windows: the SSIM targets for a pixel decoder,
                   the background of the attention figure, and the clip size for "eff".
    run_config     the run's typed config (zoo.config.RunConfig), for families that need its data, loss and
                   seed (planning).

    Notes: one line per metric not reported, saying why (no true actions, horizons longer than the windows, no
    attention maps in this IDM, umap-learn missing, no pixel decoder), plus how the CPU peak memory was measured.
    """
    families = [family_config(m, (configs or {}).get(m)) for m in dict.fromkeys(metrics)]  # all checked up front
    lam = inputs.lam
    lam.to(inputs.device)
    was_training = lam.training
    lam.eval()
    values: dict[str, float] = {}
    figures: dict[str, bytes] = {}
    notes: list[str] = []
    try:
        for entry, cfg in families:
            with torch.no_grad():  # eff and planning train copies of the model: they enable gradients themselves
                result = entry.cls(inputs, cfg)
            values.update(result.values)
            figures.update(result.figures)
            notes += result.notes
            if on_family is not None:
                on_family(entry.name, result)
    finally:
        lam.train(was_training)
    return values, figures, notes


FACTS = MetricFacts(chance_of, is_deterministic, higher_is_better)  # what the analysis wing is handed
