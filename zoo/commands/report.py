"""`zoo report SWEEP`: a sweep's report (its table, claims and figures) written and printed."""
from __future__ import annotations

import sys
from pathlib import Path

import mlflow

from zoo import state_root
from zoo.analysis.claims import judge_report
from zoo.analysis.mismatch import conclusion, mismatch
from zoo.atomic import atomic_write
from zoo.metrics import FACTS
from zoo.render.report import build
from zoo.render.table import FORMATS
from zoo.sweep.stored import open_sweep


def main(target: str, out: str | None, tracking_uri: str | None) -> int:

    sweep = open_sweep(target, tracking_uri)
    client = mlflow.MlflowClient(sweep.uri)
    table = mismatch(sweep.runs, FACTS, sweep.report.get("metrics") or [])
    page = build(sweep, client, table)
    path = Path(out) if out else state_root() / "reports" / f"{sweep.name}.html"
    atomic_write(path, page)
    client.log_text(sweep.parent_id, page, f"report/{sweep.name}{FORMATS['html']}")
    print(f"report of sweep {sweep.name} ({len(sweep.runs)} trials): {path}")
    print(conclusion(table))
    for v in judge_report(sweep.report, sweep.runs, FACTS):
        print(f"claim {v.claim.text}: {v.verdict} ({v.statistic() if v.pairs else v.reason})")
    if len(table):
        print(table[["metric", "n", "presets", "alignment", "low", "high", "verdict"]].to_string(
            index=False, float_format="%+.3f"))
    print(f"logged to parent run {sweep.parent_id} as report/{sweep.name}.html", file=sys.stderr)
    return 0
