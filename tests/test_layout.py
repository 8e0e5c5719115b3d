"""The package layout rules of issue 11, checked on the source (AST, no imports run).

* The import graph of ``modal_db`` and ``maneuver`` has no cycle: every ``import`` counts,
  module-level, function-level and ``TYPE_CHECKING`` alike, since a cycle hidden in a
  function is still two modules that cannot be understood apart.
* Only the command layer prints or exits: ``modal_db/cli.py`` and ``maneuver/cli.py``; and
  the MeshCat bridge's own process entry (``maneuver/viewer/server.py``, ``_serve`` and its
  ``__main__`` block, and its parent watch), which speaks a line protocol to its parent on stdout.
* No module imports a private (underscore) name from another module.
* No argparse object outside the command layers: no function elsewhere reads attributes of a
  parameter named ``args`` (the command layers' name for the parsed namespace), and only
  they (and the MeshCat bridge's process entry, which parses its own two ports) import
  ``argparse``; the library takes values, so that a Python caller needs no namespace.
* No function is longer than ``MAX_BODY`` lines, docstring excluded (issue 11: "functions stay
  short enough to read"): 80 lines is what fits a screen beside its docstring.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("modal_db", "maneuver")
COMMAND_LAYER = {"modal_db/cli.py", "maneuver/cli.py"}
MAX_BODY = 80
PROCESS_ENTRY = {("maneuver/viewer/server.py", f) for f in ("_serve", "_watch_parent", None)}


def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            parts = f.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = f
    return out


def imports(name: str, path: Path, known: dict) -> list[tuple[str, list[str]]]:
    """(imported module, imported names) of every import statement in the file."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = [a.name for a in node.names]
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in known]
            out.append((target, names))
            out.extend((s, []) for s in subs)
        elif isinstance(node, ast.Import):
            out.extend((a.name, []) for a in node.names)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_import_graph_has_no_cycle():
    known = modules()
    graph = {m: set() for m in known}
    for name, path in known.items():
        for target, _ in imports(name, path, known):
            if target in known and target != name and target not in PACKAGES:
                graph[name].add(target)
    assert len(graph) > 40  # the walk saw the packages
    assert cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_private_name_is_imported_across_modules():
    known = modules()
    found = []
    for name, path in known.items():
        for target, names in imports(name, path, known):
            if target.split(".")[0] in PACKAGES and target != name:
                found += [f"{name}: {target}.{n}" for n in names
                          if n.startswith("_") and not n.startswith("__")]
    assert found == []


def _enclosing_functions(tree: ast.AST) -> dict[ast.AST, str | None]:
    owner: dict[ast.AST, str | None] = {}

    def walk(node, fn):
        for child in ast.iter_child_nodes(node):
            name = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                and fn is None else fn
            owner[child] = name
            walk(child, name)

    walk(tree, None)
    return owner


def printing_or_exiting(path: Path) -> list[tuple[int, str | None]]:
    """(line, top-level function or None) of every print, sys.exit, exit, quit and
    ``raise SystemExit`` in a file."""
    tree = ast.parse(path.read_text())
    owner = _enclosing_functions(tree)
    out = []
    for node in ast.walk(tree):
        hit = False
        if isinstance(node, ast.Call):
            f = node.func
            hit = (isinstance(f, ast.Name) and f.id in ("print", "exit", "quit")) or (
                isinstance(f, ast.Attribute) and f.attr in ("exit", "_exit")
                and isinstance(f.value, ast.Name) and f.value.id in ("sys", "os"))
        elif isinstance(node, ast.Raise) and node.exc is not None:
            e = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            hit = isinstance(e, ast.Name) and e.id == "SystemExit"
        if hit:
            out.append((node.lineno, owner.get(node)))
    return out


def test_only_the_command_layer_prints_or_exits():
    offenders = []
    for path in modules().values():
        rel = path.relative_to(ROOT).as_posix()
        if rel in COMMAND_LAYER:
            continue
        offenders += [f"{rel}:{line} ({fn})" for line, fn in printing_or_exiting(path)
                      if (rel, fn) not in PROCESS_ENTRY]
    assert offenders == []
    # The check sees what it looks for.
    assert printing_or_exiting(ROOT / "maneuver" / "cli.py")


def long_functions(path: Path, limit: int = MAX_BODY) -> list[tuple[str, int]]:
    """(name, body lines) of each function in ``path`` whose body, from the line after its
    docstring (or its ``def`` line if none) to its last line, is longer than ``limit``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        first = node.body[0]
        doc = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
            and isinstance(first.value.value, str)
        start = first.end_lineno + 1 if doc else node.lineno
        if node.end_lineno - start + 1 > limit:
            out.append((node.name, node.end_lineno - start + 1))
    return out


def test_no_function_is_longer_than_a_screen():
    offenders = [f"{p.relative_to(ROOT).as_posix()}: {name} ({n} lines)"
                 for p in modules().values() for name, n in long_functions(p)]
    assert offenders == []
    # The check sees what it looks for: with a limit of 5 lines, this module's functions.
    assert long_functions(Path(__file__), 5)


def reading_args(source: str) -> list[tuple[int, str]]:
    """(line, name) of each function in ``source`` that reads an attribute of its parameter
    named ``args`` (``args.x`` or ``getattr(args, ...)``)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        a = node.args
        if "args" not in {p.arg for p in a.posonlyargs + a.args + a.kwonlyargs}:
            continue
        for n in ast.walk(node):
            attr = isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) \
                and n.value.id == "args"
            get = isinstance(n, ast.Call) and isinstance(n.func, ast.Name) \
                and n.func.id == "getattr" and n.args and isinstance(n.args[0], ast.Name) \
                and n.args[0].id == "args"
            if attr or get:
                out.append((node.lineno, node.name))
                break
    return out


def importing_argparse(source: str) -> bool:
    """Whether ``source`` imports argparse (anywhere, function-level included)."""
    return any(isinstance(n, ast.Import) and any(a.name == "argparse" for a in n.names)
               or isinstance(n, ast.ImportFrom) and n.module == "argparse"
               for n in ast.walk(ast.parse(source)))


def test_no_argparse_object_outside_the_command_layers():
    readers, importers = [], []
    for path in modules().values():
        rel = path.relative_to(ROOT).as_posix()
        if rel in COMMAND_LAYER:
            continue
        source = path.read_text()
        readers += [f"{rel}:{line} ({fn})" for line, fn in reading_args(source)]
        if importing_argparse(source) and rel != "maneuver/viewer/server.py":
            importers.append(rel)
    assert readers == [] and importers == []
    # The checks see what they look for: the command layer's own functions, and a library
    # function taking the namespace as run.py's engine_options once did.
    cli = (ROOT / "maneuver" / "cli.py").read_text()
    assert reading_args(cli) and importing_argparse(cli)
    assert reading_args("def engine_options(scen, args):\n"
                        "    return getattr(args, 'exudyn_step', None)\n") == \
        [(1, "engine_options")]
