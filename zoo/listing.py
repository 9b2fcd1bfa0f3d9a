"""`zoo list`: registered components and the presets' trainable parameter counts."""
from __future__ import annotations

import json

import torch

from components.lam import PARTS
from registry import list_components
from zoo.config import build_lam, load_config, preset_names


def preset_params(preset: str, scale: str) -> dict:
    """Trainable parameters of a preset, counted on the meta device (instant at the paper scale)."""
    cfg = load_config([f"preset={preset}", f"scale={scale}"])
    with torch.device("meta"):
        lam = build_lam(cfg)
    parts = lam.part_params()
    return {"params": sum(parts.values()), "parts": parts}


def listing(slot: str | None = None, scale: str = "paper", pattern: str = "*") -> dict:
    components = {s: {n: {"doc": doc} for n, doc in names.items()} for s, names in list_components(pattern, slot).items()}
    presets = {} if slot else {p: preset_params(p, scale) for p in preset_names()}
    return {"components": components, "presets": presets}


def render(data: dict, scale: str) -> str:
    lines = []
    for slot, names in data["components"].items():
        lines.append(f"{slot}:")
        lines += [f"  {name:<22} {entry['doc']}" for name, entry in names.items()]
    if data["presets"]:
        lines.append(f"\npresets (trainable params at scale={scale}):")
        lines.append(f"  {'preset':<18} {'total':>9} " + " ".join(f"{p:>10}" for p in PARTS))
        for name, entry in data["presets"].items():
            parts = " ".join(f"{entry['parts'][p] / 1e6:>9.2f}M" for p in PARTS)
            lines.append(f"  {name:<18} {entry['params'] / 1e6:>8.2f}M {parts}")
    return "\n".join(lines)


def main(slot: str | None, scale: str, as_json: bool, pattern: str = "*") -> int:
    data = listing(slot, scale, pattern)
    print(json.dumps(data, indent=2) if as_json else render(data, scale))
    return 0
