"""The shape of the package, from its source: no import cycle among zoo/ modules (function-local imports included),
and the analysis wing pure (no MLflow, Ray or renderer)."""
import ast
from pathlib import Path

import zoo

ROOT = Path(zoo.__file__).parent
RENDERERS = ("zoo.render", "zoo.ui", "matplotlib")


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Every module `name` imports, anywhere in its body; `from pkg import sub` counts as importing pkg.sub."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            subs = [f"{base}.{alias.name}" for alias in node.names if f"{base}.{alias.name}" in modules]
            found.update(subs or [base])
    return found - {name}


def test_no_import_cycle_among_zoo_modules():
    modules = _modules()
    graph = {name: {m for m in _imports(name, path, modules) if m in modules} for name, path in modules.items()}
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(name: str, path: list[str]) -> None:
        state[name] = 1
        for nxt in sorted(graph[name]):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt, path + [nxt])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])


def test_the_analysis_wing_imports_no_mlflow_ray_or_renderer():
    """Nor through another zoo module: the closure of its imports within zoo is checked."""
    modules = _modules()
    for name in (n for n in modules if n.startswith("zoo.analysis")):
        seen, todo = set(), [name]
        while todo:
            current = todo.pop()
            for m in _imports(current, modules[current], modules):
                bad = m.split(".")[0] in ("mlflow", "ray") or m.startswith(RENDERERS)
                assert not bad, f"{name} imports {m}" + (f" (through {current})" if current != name else "")
                if m in modules and m not in seen:
                    seen.add(m)
                    todo.append(m)
