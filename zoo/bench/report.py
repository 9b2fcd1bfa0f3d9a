"""BENCHMARKS.md: one section per benchmark, each replaced in place when that benchmark runs again."""
from __future__ import annotations

import os
import platform
import re
import subprocess
from pathlib import Path

import torch

from zoo import PACKAGE_DIR
from zoo.atomic import atomic_write

HEADER = ("# Benchmarks\n\nWritten by `zoo bench efficiency` and `zoo bench sweep`; each section says the machine and "
          "the commit it was measured at. Speed numbers are ratios measured side by side in one run.\n")


def commit() -> str:
    """The checked-out commit, with `+dirty` when tracked files differ from it."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=PACKAGE_DIR, capture_output=True, text=True,
                              check=False).stdout.strip()

    sha = git("rev-parse", "--short=10", "HEAD") or "unknown"
    return sha + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")


def machine(device: str = "cpu") -> str:
    """One line: CPU model and cores, torch threads, GPU when used, the load average (the machine may be shared)."""
    cpu = platform.processor() or platform.machine()
    try:
        names = re.findall(r"^model name\s*:\s*(.+)$", Path("/proc/cpuinfo").read_text(), re.MULTILINE)
        cpu = names[0] if names else cpu
    except OSError:
        pass
    parts = [f"{cpu}, {os.cpu_count()} cores", f"torch {torch.__version__}, {torch.get_num_threads()} threads"]
    if device == "cuda" and torch.cuda.is_available():
        parts.append(f"GPU {torch.cuda.get_device_name()}")
    if hasattr(os, "getloadavg"):
        parts.append("load average {:.1f} {:.1f} {:.1f} at the end (other jobs shared the CPU)".format(*os.getloadavg()))
    return "; ".join(parts)


def write_section(path: Path, name: str, body: str) -> None:
    """Replace (or append) the section `## name` of the Markdown file at path, keeping every other section."""
    path = Path(path)
    text = path.read_text() if path.exists() else HEADER
    section = f"## {name}\n\n{body.strip()}\n"
    pattern = re.compile(rf"^## {re.escape(name)}\n.*?(?=^## |\Z)", re.DOTALL | re.MULTILINE)
    if pattern.search(text):
        text = pattern.sub(lambda _: section + "\n", text, count=1).rstrip() + "\n"
    else:
        text = text.rstrip() + "\n\n" + section
    atomic_write(path, text)


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)
