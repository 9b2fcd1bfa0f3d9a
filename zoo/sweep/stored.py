"""A stored sweep opened with the sweep files as its fallback: a typo is matched against the files' names too, and a
parent that logged no spec (an older zoo) takes its file's."""
from __future__ import annotations

import dataclasses

from registry import ConfigError
from zoo.store.sweeps import SweepRuns
from zoo.store.sweeps import open_sweep as open_stored


class _Files:
    def names(self) -> list[str]:
        from zoo.sweep.spec import sweep_names

        return sweep_names()

    def spec(self, name: str) -> dict:
        from zoo.sweep.spec import read

        try:
            return dataclasses.asdict(read(name))
        except ConfigError:
            return {"name": name}


FILES = _Files()


def open_sweep(target: str, tracking_uri: str | None = None) -> SweepRuns:
    """`zoo table/report/export/results TARGET`: a sweep's name, a sweep file's path, or a parent run id."""
    return open_stored(target, tracking_uri, FILES)
