"""`zoo demo`: a sweep that learns in about two minutes on 2 cores, its table, and where to look at it.

The sweep is zoo/sweeps/demo.yaml: the minimal LAM of docs/learning.md with two IDMs on a small built-in world.
After it runs, each trial's probe R² is checked against its random-IDM reference (zoo/analysis/chance.py's rule),
so the demo says whether what it shows learned, and exits 1 when it did not.
"""
from __future__ import annotations

import pandas as pd

from zoo.analysis.chance import Chance, progress

SWEEP = "demo"
PROBE = Chance("probe/r2", "probe/r2_random_idm", 1.0)


def learned_lines(runs) -> tuple[bool, list[str]]:
    """(every trial learned, one line per trial: its probe R² against its random IDM's)."""
    # each trial against its own reference: the two IDMs are two rows, each with its own chance level
    each = [progress(runs.iloc[[i]], PROBE) for i in range(len(runs))]
    share = pd.concat(each) if each and all(e is not None for e in each) else None
    if share is None:
        return False, ["no trial logged probe/r2 and its random-IDM reference"]
    lines = [f"  {name}: probe R² {r2:.2f} against {ref:.2f} for a random IDM ({'learned' if p >= 0 else 'at chance'})"
             for name, r2, ref, p in zip(runs["name"], runs["probe/r2"], runs["probe/r2_random_idm"], share)]
    return bool((share >= 0).all()), lines
