"""`zoo list`: registered components and the presets' trainable parameter counts."""
from __future__ import annotations

from fnmatch import fnmatch

import torch

from components.lam import PARTS
from registry import METRICS, SLOTS, ConfigError, closest, list_components
from zoo.config import build_lam, load_config, preset_names


def preset_params(preset: str, scale: str) -> dict:
    """Trainable parameters of a preset, counted on the meta device (instant at the paper scale)."""
    run = load_config([f"preset={preset}", f"scale={scale}"])
    with torch.device("meta"):
        lam = build_lam(run)
    parts = lam.part_params()
    return {"params": sum(parts.values()), "parts": parts}


def component_params(slot: str, name: str, scale: str) -> int | None:
    """Trainable parameters of one component at a scale (its conf/ sizes, the scale's dims), on the meta device;
    None when it cannot be built alone (e.g. an encoder whose extra is not installed)."""
    try:
        run = load_config([f"scale={scale}", f"{slot}={name}"])
        with torch.device("meta"):
            module = run.parts[slot].build(run.dims)
    except (ConfigError, ImportError, RuntimeError, TypeError, ValueError):
        return None
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def sweep_listing(pattern: str = "*") -> dict:
    """The sweep files a bare name finds (the project's sweeps/, then zoo's), with their descriptions."""
    import fnmatch

    from omegaconf import OmegaConf

    from zoo.sweep.spec import find, sweep_names

    out = {}
    for name in sweep_names():
        if fnmatch.fnmatch(name, pattern):
            path = find(name)
            try:
                description = str(OmegaConf.load(path).get("description", ""))
            except Exception:  # noqa: BLE001 (a broken file is listed; `zoo sweep NAME` says what is wrong)
                description = "(does not parse: zoo sweep NAME --dry-run says why)"
            out[name] = {"description": description, "file": str(path)}
    return out


def metric_families(pattern: str = "*") -> dict:
    from zoo.metrics import load_families

    load_families()
    return {n: {"doc": METRICS.get(n).doc, "keys": list(METRICS.get(n).keys)} for n in METRICS.names(pattern)}


LISTS = ("metrics", "presets", "sweeps")  # what `zoo list` shows besides the component slots


def listing(slot: str | None = None, scale: str = "paper", pattern: str = "*") -> dict:
    """`slot` is a component slot (with each component's parameters at `scale`), `metrics`, `presets`, `sweeps`, or
    None (components, metric families and presets)."""
    if slot is not None and slot not in LISTS and slot not in SLOTS:
        raise ConfigError(f"unknown slot '{slot}': {closest(slot, [*SLOTS, *LISTS])}")
    components = {} if slot in LISTS else {
        s: {n: {"doc": doc} for n, doc in names.items()} for s, names in list_components(pattern, slot).items()}
    if slot in SLOTS:  # one slot: cheap enough to build each of its components alone
        for name, entry in components[slot].items():
            entry["params"] = component_params(slot, name, scale)
    metrics = metric_families(pattern) if slot in (None, "metrics") else {}
    presets = {p: preset_params(p, scale) for p in preset_names() if fnmatch(p, pattern)} if slot in (None, "presets") \
        else {}
    sweeps = sweep_listing(pattern) if slot == "sweeps" else {}
    return {"components": components, "metrics": metrics, "presets": presets, "sweeps": sweeps}


def render(data: dict, scale: str) -> str:
    lines = []
    for slot, names in data["components"].items():
        lines.append(f"{slot}:")
        lines += [f"  {name:<22} {_count(entry.get('params', False))}{entry['doc']}" for name, entry in names.items()]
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
    if data["sweeps"]:
        lines.append("sweeps (zoo sweep NAME; the project's sweeps/ first, then zoo's):")
        lines += [f"  {name:<22} {entry['description']}" for name, entry in data["sweeps"].items()]
    return "\n".join(lines)


def _count(params) -> str:
    """A component's parameter column: `1.23M ` when counted, `    ?  ` when it cannot be built alone."""
    if params is False:
        return ""
    return f"{params / 1e6:>7.3f}M  " if params is not None else f"{'?':>8}  "
