"""`zoo demo`: a small sweep that learns on the built-in world, and its table, in a few minutes."""
from __future__ import annotations

import time

from zoo.demo import SWEEP, learned_lines
from zoo.sweep.run import run
from zoo.sweep.stored import open_sweep


def main(tracking_uri: str | None = None) -> int:

    started = time.time()
    code = run(SWEEP, [], tracking_uri=tracking_uri)
    if code != 0:
        return code
    sweep = open_sweep(SWEEP, tracking_uri)
    ok, lines = learned_lines(sweep.runs)
    print(f"[demo] {time.time() - started:.0f} s. Does the latent carry the action? (a linear probe on held-out "
          "episodes, against the same model with its IDM re-initialised)")
    print("\n".join(lines))
    print("[demo] open it: `zoo ui` (the MLflow UI, a view of this sweep), `zoo table demo`, `zoo report demo`; "
          f"the store: {sweep.uri}")
    if not ok:
        print("[demo] a trial stayed at chance: this demo is expected to learn, please report it", flush=True)
        return 1
    return 0
