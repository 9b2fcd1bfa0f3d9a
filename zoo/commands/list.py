"""`zoo list [SLOT]`: the registry, presets and sweeps, printed or as JSON."""
from __future__ import annotations

import json

from zoo import plugins
from zoo.listing import listing, render


def main(slot: str | None, scale: str, as_json: bool, pattern: str = "*") -> int:

    plugins.load()  # a user's own components are listed with zoo's
    data = listing(slot, scale, pattern)
    print(json.dumps(data, indent=2) if as_json else render(data, scale))
    return 0
