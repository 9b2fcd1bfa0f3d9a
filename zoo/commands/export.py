"""`zoo export SWEEP`: a finished sweep written into results/ as a record folder."""
from __future__ import annotations

from pathlib import Path

from zoo.record.export import export_sweep, size_mb
from zoo.store.tags import Role, Tag
from zoo.sweep.stored import open_sweep


def main(target: str, out: str | None, checkpoints: bool, tracking_uri: str | None) -> int:
    sweep = open_sweep(target, tracking_uri)
    folder, export = export_sweep(sweep, Path(out) if out else None, checkpoints)
    trials = sum(r.tags.get(Tag.ROLE) == Role.TRIAL for r in export.runs)
    print(f"exported sweep {export.sweep} (parent {export.parent}, {len(export.runs)} runs, {trials} trials"
          f"{', with checkpoints' if checkpoints else ''}) to {folder}: {size_mb(folder):.2f} MB")
    return 0
