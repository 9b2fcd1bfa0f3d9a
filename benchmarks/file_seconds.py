"""Each test file's seconds, from a whole suite's `--durations=0` output, into tests/file_seconds.json: the order
in which the two pytest workers take the files (tests/conftest.py, heaviest first).

    .venv/bin/pytest -q -n 2 --dist loadfile --no-loadscope-reorder --durations=0 > suite.log
    python benchmarks/file_seconds.py suite.log
"""
import collections
import json
import re
import sys
from pathlib import Path

DURATION = re.compile(r"^([\d.]+)s (?:call|setup|teardown)\s+(\S+?)::")
OUT = Path(__file__).resolve().parent.parent / "tests" / "file_seconds.json"


def file_seconds(log: str) -> dict[str, int]:
    seconds = collections.Counter()
    for line in log.splitlines():
        found = DURATION.match(line)
        if found:
            seconds[Path(found.group(2)).name] += float(found.group(1))
    return {name: round(s) for name, s in seconds.most_common() if s >= 5}  # the rest count as light


if __name__ == "__main__":
    found = file_seconds(Path(sys.argv[1]).read_text())
    if not found:
        sys.exit(f"{sys.argv[1]}: no durations found; run pytest with --durations=0")
    OUT.write_text(json.dumps(found, indent=1) + "\n")
    print(f"{OUT}: {len(found)} files, {sum(found.values())} s")
