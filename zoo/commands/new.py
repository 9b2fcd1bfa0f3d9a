"""`zoo new idm|fdm NAME`: a plugin component's module and YAML, ready to train."""
from __future__ import annotations

from zoo import project_root
from zoo.scaffold import write


def main(slot: str, name: str) -> int:
    root = project_root()
    for path in write(slot, name, root):
        print(f"wrote {path}")
    print(f"next (from {root}):\n"
          f"  ZOO_PLUGINS={name} zoo list {slot}\n"
          f"  ZOO_PLUGINS={name} zoo train {slot}={name} scale=tiny\n"
          f"  ZOO_PLUGINS={name} zoo sweep YOUR_SWEEP   # with grid: {{{slot}: [{name}, ...]}}")
    return 0
