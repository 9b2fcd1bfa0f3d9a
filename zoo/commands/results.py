"""`zoo results [SWEEP ...]`: RESULTS.md rebuilt from the record and the store."""
from __future__ import annotations

import sys
from pathlib import Path

import mlflow

from zoo import state_root
from zoo.analysis.claims import FAILS, HOLDS, INCONCLUSIVE, NOT_TESTED
from zoo.atomic import atomic_write
from zoo.record.sources import open_sources
from zoo.render.results_md import page, paper_sweeps, section
from zoo.store.backend import init_store
from zoo.store.runs import create_results_run
from zoo.sweep.spec import read


def main(names: list[str] | None, out: str | None, tracking_uri: str | None, replace_finished: bool = False) -> int:
    for name in names or []:
        read(name)  # an unknown sweep fails here, in one line
    sources, store = open_sources(tracking_uri)
    sections = [section(name, sources, replace_finished) for name in (names or paper_sweeps())]
    text = page(sections, sources)
    path = Path(out) if out else state_root() / "RESULTS.md"
    atomic_write(path, text)  # a kill or a full disk leaves the old RESULTS.md, never half of one
    ran = sum(s.ran for s in sections)
    print(f"{path}: {ran} of {len(sections)} sweeps measured, "
          f"{sum(s.counts.get(HOLDS, 0) for s in sections)} claims hold, "
          f"{sum(s.counts.get(FAILS, 0) for s in sections)} do not, "
          f"{sum(s.counts.get(INCONCLUSIVE, 0) for s in sections)} inconclusive, "
          f"{sum(s.counts.get(NOT_TESTED, 0) for s in sections)} not tested")
    if store:  # a clone with the record alone has no store to log a copy to
        client = mlflow.MlflowClient(store)
        run_id = create_results_run(client, init_store(store), text)
        print(f"logged to run {run_id} as RESULTS.md", file=sys.stderr)
    return 0
