"""`zoo list`: registered components and the presets' trainable parameter counts."""
from __future__ import annotations

import json

import torch

from components.lam import PARTS
from registry import METRICS, SLOTS, ConfigError, closest, list_components
from zoo.config import build_lam, load_config, preset_names


def preset_params(preset: str, scale: str) -> dict:
    """Trainable parameters of a preset, counted on the meta device (instant at the paper scale)."""
    cfg = load_config([f"preset={preset}", f"scale={scale}"])
    with torch.device("meta"):
        lam = build_lam(cfg)
    parts = lam.part_params()
    return {"params": sum(parts.values()), "parts": parts}


def metric_families(pattern: str = "*") -> dict:
    from zoo.metrics import load_families

    load_families()
    return {n: {"doc": METRICS.get(n).doc, "keys": list(METRICS.get(n).keys)} for n in METRICS.names(pattern)}


def listing(slot: str | None = None, scale: str = "paper", pattern: str = "*") -> dict:
    """`slot` is a component slot, `metrics` (the metric families) or None (everything)."""
    if slot is not None and slot != "metrics" and slot not in SLOTS:
        raise ConfigError(f"unknown slot '{slot}': {closest(slot, [*SLOTS, 'metrics'])}")
    components = {} if slot == "metrics" else {
        s: {n: {"doc": doc} for n, doc in names.items()} for s, names in list_components(pattern, slot).items()}
    metrics = metric_families(pattern) if slot in (None, "metrics") else {}
    presets = {} if slot else {p: preset_params(p, scale) for p in preset_names()}
    return {"components": components, "metrics": metrics, "presets": presets}


def render(data: dict, scale: str) -> str:
    lines = []
    for slot, names in data["components"].items():
        lines.append(f"{slot}:")
        lines += [f"  {name:<22} {entry['doc']}" for name, entry in names.items()]
    if data["metrics"]:
        lines.append("metrics (families for eval.metrics, each configured by eval.<family>):")
        for name, entry in data["metrics"].items():
            lines.append(f"  {name:<22} {entry['doc']}")
            if entry["keys"]:  # what sweep files name in report.metrics, claims and search.metric
                lines.append(f"  {'':<22} keys: {', '.join(entry['keys'])}")
    if data["presets"]:
        lines.append(f"\npresets (trainable params at scale={scale}):")
        lines.append(f"  {'preset':<18} {'total':>9} " + " ".join(f"{p:>10}" for p in PARTS))
        for name, entry in data["presets"].items():
            parts = " ".join(f"{entry['parts'][p] / 1e6:>9.2f}M" for p in PARTS)
            lines.append(f"  {name:<18} {entry['params'] / 1e6:>8.2f}M {parts}")
    return "\n".join(lines)


def main(slot: str | None, scale: str, as_json: bool, pattern: str = "*") -> int:
    from zoo import plugins

    plugins.load()  # a user's own components are listed with zoo's
    data = listing(slot, scale, pattern)
    print(json.dumps(data, indent=2) if as_json else render(data, scale))
    return 0
