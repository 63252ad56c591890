"""The package's imports, read from its source: no cycle between modules, no private name
taken from another subpackage, no module past the size a reader takes in at once.

The checks take ``(module name, source)`` pairs, so that the planted packages below prove
each of them fails when it should."""

from __future__ import annotations

import ast
import pkgutil
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

import motionspec

MAX_LINES = 600
#: The modules allowed past MAX_LINES, each with its reason.
LONG_MODULES = {
    "motionspec.interval.tape": "mirrors interval/arith.py rule by rule",
    "motionspec.interval.arith": "mirrors interval/tape.py rule by rule",
}

Sources = Sequence[tuple[str, str]]


def package_sources(paths: Sequence[str], prefix: str) -> list[tuple[str, str]]:
    """``(module name, source)`` of every Python module under ``paths`` (a package's
    ``__path__``; ``prefix`` its name and a dot), packages' ``__init__`` included."""
    found = []
    for info in pkgutil.walk_packages(paths, prefix):
        folder = Path(info.module_finder.path)
        leaf = info.name.rsplit(".", 1)[-1]
        path = folder / leaf / "__init__.py" if info.ispkg else folder / f"{leaf}.py"
        if path.is_file():  # not a compiled extension
            found.append((info.name, path.read_text(encoding="utf-8")))
    root = prefix.rstrip(".")
    init = Path(paths[0]) / "__init__.py"
    return [(root, init.read_text(encoding="utf-8")), *found]


def _packages(modules: Sources) -> set[str]:
    names = {name for name, _ in modules}
    return {name for name in names if any(other.startswith(name + ".") for other in names)}


def _is_type_checking(node: ast.AST) -> bool:
    """Whether ``node`` is an ``if TYPE_CHECKING:``, whose body never runs."""
    if not isinstance(node, ast.If):
        return False
    test = node.test
    return (test.attr if isinstance(test, ast.Attribute) else getattr(test, "id", None)) \
        == "TYPE_CHECKING"


def _imports(tree: ast.AST, at_import_only: bool) -> Iterator[ast.Import | ast.ImportFrom]:
    """The import statements of ``tree``; ``at_import_only``: those that run when the module
    is imported (not in a function's body, nor under ``if TYPE_CHECKING:``)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif at_import_only and isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef
                                           | ast.Lambda):
            continue
        elif at_import_only and _is_type_checking(node):
            stack.extend(node.orelse)
        else:
            stack.extend(ast.iter_child_nodes(node))


def _absolute(node: ast.ImportFrom, importer: str, packages: set[str]) -> str:
    if not node.level:
        return node.module or ""
    base = importer if importer in packages else importer.rsplit(".", 1)[0]
    for _ in range(node.level - 1):
        base = base.rsplit(".", 1)[0]
    return f"{base}.{node.module}" if node.module else base


def _ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts))]


def import_graph(modules: Sources) -> dict[str, set[str]]:
    """Module -> the modules of ``modules`` that importing it runs first (imports inside
    functions left out): those it names and the packages above them that are not its own
    (its own are being imported already, and give a submodule without running again)."""
    names = {name for name, _ in modules}
    packages = _packages(modules)
    graph: dict[str, set[str]] = {}
    for importer, source in modules:
        edges = graph.setdefault(importer, set())
        own = set(_ancestors(importer))
        for node in _imports(ast.parse(source), at_import_only=True):
            if isinstance(node, ast.Import):
                named = [alias.name for alias in node.names]
            else:
                # A submodule taken from the importer's own package does not run that
                # package's __init__ again; any other name from a package does.
                base = _absolute(node, importer, packages)
                subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in names]
                named = subs + ([base] if base not in own or len(subs) < len(node.names)
                                else [])
            for target in named:
                if target in names:
                    edges.add(target)
                    edges.update(p for p in _ancestors(target) if p in names and p not in own)
        edges.discard(importer)
    return graph


def import_cycles(modules: Sources) -> list[list[str]]:
    """The import cycles a depth-first walk of ``modules`` meets, each as the modules
    around it (its first one last again); empty when there is none."""
    graph = import_graph(modules)
    state: dict[str, str] = {}  # "open" while on the path, then "done"
    path: list[str] = []
    cycles = []

    def visit(name: str) -> None:
        state[name] = "open"
        path.append(name)
        for target in sorted(graph.get(name, ())):
            if state.get(target) == "open":
                cycles.append([*path[path.index(target):], target])
            elif target not in state:
                visit(target)
        path.pop()
        state[name] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name)
    return cycles


def _group(name: str) -> str:
    """The top-level subpackage (or module) of the root package a module belongs to."""
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else ""


def private_imports(modules: Sources) -> list[str]:
    """Every ``from ROOT.X import _name`` (anywhere in a module, functions included) whose
    module is in another top-level subpackage than the importer: ``importer:line: from
    module import name``."""
    packages = _packages(modules)
    found = []
    for importer, source in modules:
        root = importer.split(".")[0]
        for node in _imports(ast.parse(source), at_import_only=False):
            if not isinstance(node, ast.ImportFrom):
                continue
            module = _absolute(node, importer, packages)
            if module.split(".")[0] != root or _group(module) == _group(importer):
                continue
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.endswith("__"):
                    found.append(f"{importer}:{node.lineno}: from {module} import {alias.name}")
    return found


def long_modules(modules: Sources, allowed: set[str]) -> list[str]:
    """``name (lines)`` of each module over MAX_LINES lines that ``allowed`` does not name."""
    return [f"{name} ({len(source.splitlines())})" for name, source in modules
            if len(source.splitlines()) > MAX_LINES and name not in allowed]


@pytest.fixture(scope="module")
def sources() -> list[tuple[str, str]]:
    return package_sources(motionspec.__path__, "motionspec.")


def test_every_module_is_read(sources) -> None:
    names = {name for name, _ in sources}
    assert {"motionspec", "motionspec.atlas", "motionspec.replan.solver",
            "motionspec.cli"} <= names
    assert set(LONG_MODULES) <= names  # an exception for a module gone is stale


def test_no_import_cycle(sources) -> None:
    assert import_cycles(sources) == []


def test_no_private_name_of_another_subpackage(sources) -> None:
    assert private_imports(sources) == []


def test_modules_stay_small(sources) -> None:
    assert long_modules(sources, set(LONG_MODULES)) == []


def _plant(root: Path, files: dict[str, str]) -> list[tuple[str, str]]:
    """Write ``files`` (paths under ``root``) and read them back as ``(module name,
    source)`` pairs, without importing them: the checks read source only."""
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    modules = []
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        modules.append((".".join(parts[:-1] if parts[-1] == "__init__" else parts),
                        path.read_text()))
    return modules


def test_the_checks_catch_what_they_are_for(tmp_path) -> None:
    modules = _plant(tmp_path, {
        "planted/__init__.py": "",
        "planted/a/__init__.py": "from planted.a.w import v\n",
        "planted/a/w.py": "from planted.a import x\n\nv = 1\n",  # a submodule: no cycle
        "planted/a/x.py": "from planted.b.y import shown\n\n_hidden = 1\n",
        "planted/a/z.py": "from planted.a.x import _hidden\n",  # its own package's: fine
        "planted/b/__init__.py": "from planted.b.y import shown\n",
        "planted/b/y.py": "shown = 2\n\n\ndef late():\n    from planted.a.x import _hidden\n",
        "planted/c.py": "import planted.d\n",
        "planted/d.py": "from planted.c import *\n",
        "planted/e.py": "def lazy():\n    import planted.f\n",  # inside a function: no edge
        "planted/f.py": "import planted.e\n" + "x = 1\n" * MAX_LINES,
        "planted/g.py": "from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n"
                        "    import planted.h\n",  # never runs: no edge
        "planted/h.py": "import planted.g\n",
    })
    assert import_cycles(modules) == [["planted.c", "planted.d", "planted.c"]]
    assert private_imports(modules) == ["planted.b.y:5: from planted.a.x import _hidden"]
    assert long_modules(modules, set()) == [f"planted.f ({MAX_LINES + 1})"]
    assert long_modules(modules, {"planted.f"}) == []


def test_a_package_importing_its_own_module_back_is_a_cycle(tmp_path) -> None:
    modules = _plant(tmp_path, {
        "planted/__init__.py": "",
        "planted/p/__init__.py": "from planted.p.m import thing\n",
        "planted/p/m.py": "from planted.p import other\n\nthing = 1\n",
        "planted/q.py": "from planted.p.m import thing\n",  # runs planted.p first
    })
    assert import_cycles(modules) == [["planted.p", "planted.p.m", "planted.p"]]
    assert import_graph(modules)["planted.q"] == {"planted.p", "planted.p.m"}
