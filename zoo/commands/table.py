"""`zoo table SWEEP_OR_RUNS`: a sweep's or runs' table printed or written."""
from __future__ import annotations

import sys

import mlflow

from zoo.atomic import atomic_write
from zoo.render.table import FORMATS, claims_table, is_sweep, runs_table, sweep_table, title
from zoo.sweep.stored import open_sweep


def main(target: str | list[str], fmt: str | None, metrics: list[str] | None, out: str | None,
         tracking_uri: str | None) -> int:
    fmt = fmt or next((f for f, ext in FORMATS.items() if out and out.endswith(ext)), "md")
    targets = [target] if isinstance(target, str) else list(target)
    if len(targets) > 1 or not is_sweep(targets[0], tracking_uri):
        text = runs_table(targets, fmt, metrics, tracking_uri)
        print(text)
        if out:
            atomic_write(out, text + "\n")
            print(f"written to {out}", file=sys.stderr)
        return 0
    sweep = open_sweep(targets[0], tracking_uri)
    text = sweep_table(sweep, fmt, metrics)
    if fmt == "md" and (claims := claims_table(sweep)):
        text += f"\n\n{claims}"
    print(text if fmt == "csv" else f"{title(sweep)}\n\n{text}")
    mlflow.MlflowClient(sweep.uri).log_text(sweep.parent_id, text, f"tables/{sweep.name}{FORMATS[fmt]}")
    if out:
        atomic_write(out, text + "\n")
        print(f"written to {out}", file=sys.stderr)
    return 0
