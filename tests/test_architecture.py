"""The shape of the package, from its source: no import cycle among zoo/ modules (function-local imports included),
the analysis wing pure (no MLflow, Ray or renderer), the store package at the bottom, and run roles named by
`Role` only."""
import ast
from pathlib import Path

import zoo
from zoo.store.tags import Role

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


def _in_store(name: str) -> bool:
    return name == "zoo.store" or name.startswith("zoo.store.")


def test_the_store_package_imports_nothing_from_zoo_above_it():
    """zoo.store is the bottom layer: it may import zoo.store, the root package zoo (paths, which itself imports no
    zoo module), zoo.plugins (which plugins this process loaded, logged on every run; it imports only the root) and
    anything outside zoo; function-local imports count."""
    modules = _modules()
    assert not {m for m in _imports("zoo", modules["zoo"], modules) if m.startswith("zoo.")}, "zoo/__init__.py"
    assert not {m for m in _imports("zoo.plugins", modules["zoo.plugins"], modules) if m.startswith("zoo.")}
    for name in filter(_in_store, modules):
        upward = {m for m in _imports(name, modules[name], modules)
                  if m.startswith("zoo.") and not _in_store(m) and m != "zoo.plugins"}
        assert not upward, f"{name} imports {sorted(upward)}"


ROLES = {role.value for role in Role}


def _names_the_role(node: ast.AST) -> bool:
    """`Tag.ROLE`, or the tag or column spelled out ("zoo.role", a frame's "role")."""
    return (isinstance(node, ast.Attribute) and node.attr == "ROLE"
            or isinstance(node, ast.Constant) and node.value in ("role", "zoo.role"))


def _role_literals(node: ast.AST) -> list[ast.Constant]:
    """Role strings as an operand or value: a bare constant, or the elements of a tuple, list or set."""
    items = node.elts if isinstance(node, (ast.Tuple, ast.List, ast.Set)) else [node]
    return [n for n in items if isinstance(n, ast.Constant) and n.value in ROLES]


def role_strings(source: str) -> list[tuple[int, str]]:
    """(line, value) of each role string written where a role is meant:
    - the value of a dict entry keyed by the role tag (`{Tag.ROLE: "trial"}`, tags written or a search filter);
    - a side of a comparison whose other side reads the role (`tags.get(Tag.ROLE) == "parent"`, `df["role"] == ...`);
    - an argument of a call that also passes the role tag (`tags.get(Tag.ROLE, "trial")`, `set_tag(id, Tag.ROLE, ..)`);
    - a value assigned to the role tag (`tags[Tag.ROLE] = "trial"`).
    The same words elsewhere are other things (a config group `pretrain`, a Tune key `trial`, a folder `results`, a
    run name) and are not flagged."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Dict):
            found += [c for k, v in zip(node.keys, node.values) if k is not None and _names_the_role(k)
                      for c in _role_literals(v)]
        elif isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            for i, side in enumerate(sides):
                if any(_names_the_role(n) for n in ast.walk(side)):
                    found += [c for j, other in enumerate(sides) if j != i for c in _role_literals(other)]
        elif isinstance(node, ast.Call):
            args = [*node.args, *(k.value for k in node.keywords)]
            if any(_names_the_role(a) for a in args):
                found += [c for a in args for c in _role_literals(a)]
        elif isinstance(node, ast.Assign) and any(isinstance(t, ast.Subscript) and _names_the_role(t.slice)
                                                  for t in node.targets):
            found += _role_literals(node.value)
    return sorted({(c.lineno, c.value) for c in found})


def test_role_strings_are_found_where_a_role_is_meant_only():
    """The rule below, checked on itself: each kind of role use is flagged, the same words used otherwise are not."""
    source = """
tags = {Tag.ROLE: "trial", "sweep": name}
a = run.data.tags.get(Tag.ROLE) == "parent"
b = df[df["role"] == "trial"]
c = tags.get(Tag.ROLE, "pretrain")
tags[Tag.ROLE] = "results"
d = run.data.tags.get(Tag.ROLE) in ("parent", "pretrain")
e = cache_dir("pretrain", key), "trial" in config, config["trial"]["name"], {"results": rows, "name": "trial"}
f = tags.get(Tag.ROLE) == Role.TRIAL
"""
    assert role_strings(source) == [(2, "trial"), (3, "parent"), (4, "trial"), (5, "pretrain"), (6, "results"),
                                    (7, "parent"), (7, "pretrain")]


def test_no_role_string_outside_the_store_package():
    """A run's role is written and compared as `Role.X` (zoo/store/tags.py), never as its string."""
    found = [f"{path.relative_to(ROOT.parent)}:{line}: {value!r}" for name, path in sorted(_modules().items())
             if not _in_store(name)
             for line, value in role_strings(path.read_text())]
    assert not found, "role strings (use zoo.store.tags.Role): " + ", ".join(found)


TOOL_PARSERS = ("zoo.cli", "zoo.data.cli", "zoo.bench")  # the parser, and the `zoo data` / `zoo bench` tools'


def test_commands_live_in_the_commands_package():
    """Every subcommand's `main` is in zoo/commands (besides the parsers); only the parser imports a command."""
    modules = _modules()
    for name, path in modules.items():
        tree = ast.parse(path.read_text())
        if not name.startswith("zoo.commands") and name not in TOOL_PARSERS:
            mains = [n.lineno for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "main"]
            assert not mains, f"{path.relative_to(ROOT.parent)}:{mains[0]}: a command's main; move it to zoo/commands"
        if name != "zoo.cli" and not name.startswith("zoo.commands"):
            uses = {m for m in _imports(name, path, modules) if m.startswith("zoo.commands")}
            assert not uses, f"{name} imports {sorted(uses)}: a library module never calls a command"


STORE_WRITES = {"log_text", "log_artifact", "log_artifacts", "log_metric", "log_batch", "log_param", "create_run",
                "set_tag", "set_terminated", "create_experiment"}


def test_the_renderers_format_and_neither_print_nor_write_the_store():
    for name, path in _modules().items():
        if not name.startswith("zoo.render"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call):
                called = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
                assert called not in STORE_WRITES | {"print"}, \
                    f"{path.relative_to(ROOT.parent)}:{node.lineno}: {called}(...) (the command does that)"


ALLOWED_LONG = {("zoo.cli", "_parser")}  # argparse's declarations, one statement per option


def test_no_function_over_60_lines_or_8_parameters():
    """A longer function is several steps: name them; more parameters are a config: type it (a dataclass)."""
    found = []
    for name, path in sorted(_modules().items()):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) or (name, node.name) in ALLOWED_LONG:
                continue
            a = node.args
            params = [*a.posonlyargs, *a.args, *a.kwonlyargs, *filter(None, (a.vararg, a.kwarg))]
            params = [p for p in params if p.arg not in ("self", "cls")]
            lines = node.end_lineno - node.lineno + 1
            if lines > 60 or len(params) > 8:
                found.append(f"{path.relative_to(ROOT.parent)}:{node.lineno} {node.name} ({lines} lines, "
                             f"{len(params)} parameters)")
    assert not found, "; ".join(found)


LAYERS = [  # bottom to top: a module imports from its own layer or below, never above (function-local imports count)
    ["zoo", "zoo.plugins", "zoo.store", "zoo.atomic", "zoo.faults", "zoo.diskfull", "zoo.stopping", "zoo.cores",
     "zoo.system_metrics", "zoo.optim"],
    ["zoo.analysis"],
    ["zoo.data", "zoo.checkpoint", "zoo.devices"],
    ["zoo.metrics"],  # the families and their facts; the planning family is the protocol's, above the config
    ["zoo.config"],
    ["zoo.planning", "zoo.metrics.planning"],
    ["zoo.evaluate", "zoo.train"],
    ["zoo.sweep", "zoo.record", "zoo.render", "zoo.ui", "zoo.listing", "zoo.scaffold", "zoo.demo", "zoo.bench"],
    ["zoo.commands"],
    ["zoo.cli"],
]


def _layer(name: str) -> int | None:
    """The layer of the longest prefix of `name` that LAYERS lists."""
    found = [(len(p), i) for i, layer in enumerate(LAYERS) for p in layer
             if name == p or p != "zoo" and name.startswith(p + ".")]  # the root package alone, not its modules
    return max(found)[1] if found else None


def test_every_module_has_a_layer_and_no_import_runs_up():
    modules = _modules()
    unplaced = [name for name in modules if _layer(name) is None]
    assert not unplaced, f"modules in no layer of LAYERS (place them): {unplaced}"
    upward = [f"{name} -> {m}" for name, path in sorted(modules.items()) for m in sorted(_imports(name, path, modules))
              if m in modules and _layer(m) > _layer(name)]
    assert not upward, "imports that run up the layers: " + ", ".join(upward)


TYPED_BELOW = ("zoo.train", "zoo.evaluate", "zoo.data", "zoo.metrics", "zoo.planning")  # they take zoo.config.RunConfig
DATA_DOOR = "zoo.data.sources"  # data_config: where a raw `data` node (`zoo data make`, a library user's) is typed


def test_no_dictconfig_is_passed_below_load_config():
    """train, evaluate, data, metrics and planning take the typed run config and its typed parts: none of them names
    DictConfig, so none takes one (the data package types a raw node once, at its door)."""
    named = []
    for name, path in sorted(_modules().items()):
        if name == DATA_DOOR or not any(name == p or name.startswith(p + ".") for p in TYPED_BELOW):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Name) and node.id == "DictConfig") or (
                    isinstance(node, ast.alias) and node.name == "DictConfig") or (
                    isinstance(node, ast.Attribute) and node.attr == "DictConfig"):
                named.append(f"{name}:{getattr(node, 'lineno', '?')}")
    assert not named, f"DictConfig below load_config (take the typed RunConfig or its parts): {named}"
