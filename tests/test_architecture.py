"""The import structure: no cycles among taskvet's modules, no private name used across modules.

Every ``import`` counts, at module level, inside functions and under ``TYPE_CHECKING`` alike: a
cycle hidden in a function is still a cycle. Importing ``a.b.c`` also runs the ``__init__`` of
``a`` and ``a.b``, so those count as imported too, except the packages the importer itself sits
in (a package's ``__init__`` may import its own modules, which import their siblings).

Private means a name that starts with ``_``: a private module may be imported only from inside
the package that holds it; a private function, class or constant not from another module at all.
Tests may use private names; the packages may not.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import networkx as nx
import pytest

from tests.paths import ROOT

PACKAGES = ("automaton", "mpc", "perception", "verify")


class Import(NamedTuple):
    importer: str
    module: str  # the module the statement imports, resolved
    name: str | None  # the name taken from it (``from module import name``), or None
    line: int


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {
        _module_name(path): path
        for package in PACKAGES
        for path in sorted((ROOT / package).rglob("*.py"))
    }


MODULES = _modules()


def _is_package(module: str) -> bool:
    return MODULES[module].name == "__init__.py"


def _resolve(importer: str, level: int, module: str | None) -> str:
    if level == 0:
        return module or ""
    base = importer.split(".")
    base = base if _is_package(importer) else base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join([*base, module] if module else base)


def _imports(importer: str) -> Iterator[Import]:
    tree = ast.parse(MODULES[importer].read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield Import(importer, alias.name, None, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            source = _resolve(importer, node.level, node.module)
            for alias in node.names:
                submodule = f"{source}.{alias.name}"
                if submodule in MODULES:
                    yield Import(importer, submodule, None, node.lineno)
                else:
                    yield Import(importer, source, alias.name, node.lineno)


def _ancestors(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts))]


def _graph() -> nx.DiGraph:
    graph = nx.DiGraph()
    graph.add_nodes_from(MODULES)
    for importer in MODULES:
        own = set(_ancestors(importer)) | ({importer} if _is_package(importer) else set())
        for imp in _imports(importer):
            if imp.module not in MODULES:
                continue
            targets = [imp.module, *(a for a in _ancestors(imp.module) if a not in own)]
            for target in targets:
                if target != importer:
                    graph.add_edge(importer, target, line=imp.line)
    return graph


def _private_parts(module: str) -> list[int]:
    parts = module.split(".")
    return [k for k, part in enumerate(parts) if part.startswith("_") and not part.startswith("__")]


def _private_violations() -> Iterator[str]:
    for importer in MODULES:
        for imp in _imports(importer):
            if imp.module.split(".")[0] not in PACKAGES:
                continue
            path = MODULES[importer]
            where = f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}:{imp.line}"
            for k in _private_parts(imp.module):
                holder = ".".join(imp.module.split(".")[:k])
                if importer != holder and not importer.startswith(holder + "."):
                    yield f"{where}: imports {imp.module}, private to {holder}"
            if imp.name is not None and imp.name.startswith("_"):
                yield f"{where}: imports the private name {imp.name} from {imp.module}"


def test_the_modules_are_found() -> None:
    assert {"automaton", "automaton.analysis", "verify.check.checker", "mpc._segment"} <= set(
        MODULES
    )
    graph = _graph()
    assert graph.has_edge("verify.check.checker", "verify.logic.ltl")
    # importing a module of another package runs that package's __init__
    assert graph.has_edge("verify.check.abstraction", "verify.logic")


def test_no_import_cycles() -> None:
    graph = _graph()
    cycles = [sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1]
    described = []
    for members in cycles:
        cycle = nx.find_cycle(graph.subgraph(members))
        described.append(
            " -> ".join(f"{a} (line {graph.edges[a, b]['line']})" for a, b in cycle)
            + f" -> {cycle[0][0]}"
        )
    assert not described, "import cycles:\n" + "\n".join(described)


def test_no_private_names_across_modules() -> None:
    found = sorted(set(_private_violations()))
    assert not found, "private names used across modules:\n" + "\n".join(found)


@pytest.mark.parametrize(
    ("importer", "text", "expected"),
    [
        ("verify.fuzz.campaign", "from automaton._tables import strides", "private to automaton"),
        (
            "verify.fuzz.campaign",
            "from verify.check.checker import _counterexample",
            "private name",
        ),
        ("perception.commands", "from perception import _network", None),
        ("mpc._controller", "from mpc._segment import segment_closest", None),
    ],
)
def test_the_private_rule_itself(
    importer: str,
    text: str,
    expected: str | None,
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
) -> None:
    """The rule flags what it should and passes a package's use of its own internals."""
    probe = tmp_path / "architecture_probe.py"
    probe.write_text(text + "\n", encoding="utf-8")
    monkeypatch.setitem(MODULES, importer, probe)
    mine = [v for v in _private_violations() if "architecture_probe" in v]
    if expected is None:
        assert mine == []
    else:
        assert len(mine) == 1 and expected in mine[0]


MAX_MODULE_LINES = 900
MAX_FUNCTION_LINES = 80  # of code: a function's docstring is documentation and does not count
# Known exceptions, each capped at its length so it cannot grow (none today).
KNOWN_LONG: dict[str, int] = {}


def _docstring_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    first = node.body[0] if node.body else None
    if (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
        and first.end_lineno is not None
    ):
        return first.end_lineno - first.lineno + 1
    return 0


def _lengths() -> Iterator[tuple[str, int, int]]:
    """(place, length, limit) of every module and function."""
    for path in MODULES.values():
        rel = str(path.relative_to(ROOT))
        text = path.read_text(encoding="utf-8")
        yield rel, len(text.splitlines()), KNOWN_LONG.get(rel, MAX_MODULE_LINES)
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                assert node.end_lineno is not None
                place = f"{rel}:{node.name}"
                length = node.end_lineno - node.lineno + 1 - _docstring_lines(node)
                yield place, length, KNOWN_LONG.get(place, MAX_FUNCTION_LINES)


def test_no_module_or_function_too_long() -> None:
    over = [f"{place}: {n} lines (at most {limit})" for place, n, limit in _lengths() if n > limit]
    assert not over, "too long:\n" + "\n".join(over)
