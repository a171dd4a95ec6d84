"""YAML with positions: a safe loader that keeps every node's line, column and raw text.

PyYAML's safe loader loses positions and silently accepts duplicate keys; spec errors need both.
This module composes the node graph with ``yaml.SafeLoader`` (never a full loader), then walks
it into :class:`Node` values that remember where they came from.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import yaml

from .errors import Problem

__all__ = ["Node", "SourceMap", "parse_yaml"]


@dataclass(slots=True, eq=False)
class Node:
    """One YAML node: ``value`` is a dict of Nodes, a list of Nodes, or a plain scalar."""

    value: Any
    line: int  # 1-based
    column: int  # 1-based
    path: str
    text: str | None = None  # raw text of a scalar, as written
    plain: bool = False  # a plain (unquoted) scalar
    keys: dict[str, tuple[int, int]] = field(default_factory=dict)  # key -> (line, column)

    @property
    def kind(self) -> str:
        if isinstance(self.value, dict):
            return "mapping"
        if isinstance(self.value, list):
            return "list"
        return "scalar"

    def get(self, key: str) -> Node | None:
        if isinstance(self.value, dict):
            found: Node | None = self.value.get(key)
            return found
        return None

    def items(self) -> Iterator[tuple[str, Node]]:
        if isinstance(self.value, dict):
            yield from self.value.items()

    def plain_value(self) -> Any:
        """The node as plain Python data (dicts, lists, scalars)."""
        if isinstance(self.value, dict):
            return {k: v.plain_value() for k, v in self.value.items()}
        if isinstance(self.value, list):
            return [v.plain_value() for v in self.value]
        return self.value


class SourceMap:
    """Where each key path of a spec was written, for errors raised after loading."""

    __slots__ = ("file", "lines", "root")

    def __init__(self, file: str, root: Node | None, lines: tuple[str, ...] = ()) -> None:
        self.file = file
        self.root = root
        self.lines = lines

    def node(self, path: str) -> Node | None:
        """The node at a ``$.a.b[2]`` path, or None."""
        if self.root is None:
            return None
        return _find(self.root, path)

    def problem(self, path: str, message: str, offset: int = 0) -> Problem:
        """A :class:`Problem` located at ``path`` (the nearest existing ancestor if it is absent).

        ``offset`` moves the column right, for a position inside a one-line scalar.
        """
        probe = path
        while True:
            node = self.node(probe)
            if node is not None:
                break
            if probe in ("$", ""):
                return Problem(self.file, 1, 1, path, message)
            probe = _parent(probe)
        column = node.column
        if offset and node.text is not None and "\n" not in node.text:
            column += offset + _quote_shift(self, node)
        return Problem(self.file, node.line, column, path, message)


def _quote_shift(source: SourceMap, node: Node) -> int:
    # A quoted scalar's column points at the quote; its text starts one later.
    if node.plain or not source.lines or node.line > len(source.lines):
        return 0
    line = source.lines[node.line - 1]
    ch = line[node.column - 1 : node.column]
    return 1 if ch in ("'", '"') else 0


def _parent(path: str) -> str:
    if path.endswith("]"):
        return path[: path.rindex("[")]
    if "." in path:
        return path[: path.rindex(".")]
    return "$"


def _find(root: Node, path: str) -> Node | None:
    node: Node | None = root
    i = 1  # skip "$"
    while node is not None and i < len(path):
        if path[i] == ".":
            j = i + 1
            while j < len(path) and path[j] not in ".[":
                j += 1
            node = node.get(path[i + 1 : j])
            i = j
        elif path[i] == "[":
            j = path.index("]", i)
            index = int(path[i + 1 : j])
            node = (
                node.value[index]
                if isinstance(node.value, list) and index < len(node.value)
                else None
            )
            i = j + 1
        else:
            return None
    return node


def key_path(parent: str, key: str) -> str:
    return f"{parent}.{key}"


def parse_yaml(text: str, file: str) -> tuple[Node | None, list[Problem]]:
    """Parse one YAML document into a :class:`Node` tree; problems instead of exceptions."""
    loader = yaml.SafeLoader(text)
    try:
        try:
            root_node = loader.get_single_node()
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
            what = exc.problem or exc.context or "invalid YAML"
            if "expected a single document" in str(exc):
                what = "the file holds more than one YAML document; a spec is one document"
            return None, [Problem(file, line, col, "$", f"YAML syntax error: {what}")]
        except yaml.YAMLError as exc:
            return None, [Problem(file, 1, 1, "$", f"YAML error: {exc}")]
        if root_node is None:
            return None, [Problem(file, 1, 1, "$", "the file is empty; a spec is a YAML mapping")]
        problems: list[Problem] = []
        root = _walk(loader, root_node, "$", file, problems)
        return root, problems
    finally:
        loader.dispose()


_COLLECTION_TAGS = frozenset({"tag:yaml.org,2002:map", "tag:yaml.org,2002:seq"})


def _walk(
    loader: yaml.SafeLoader, node: yaml.Node, path: str, file: str, problems: list[Problem]
) -> Node:
    line, col = node.start_mark.line + 1, node.start_mark.column + 1
    if not isinstance(node, yaml.ScalarNode) and node.tag not in _COLLECTION_TAGS:
        problems.append(Problem(file, line, col, path, f"unsupported YAML tag {node.tag!r}"))
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Node] = {}
        keys: dict[str, tuple[int, int]] = {}
        for key_node, value_node in node.value:
            kl, kc = key_node.start_mark.line + 1, key_node.start_mark.column + 1
            if not isinstance(key_node, yaml.ScalarNode):
                problems.append(Problem(file, kl, kc, path, "a key must be a plain name"))
                continue
            key = key_node.value
            child_path = f"{path}.{key}"
            if key in out:
                first = keys[key]
                problems.append(
                    Problem(
                        file,
                        kl,
                        kc,
                        child_path,
                        f"duplicate key {key!r} (first written at line {first[0]})",
                    )
                )
                continue
            keys[key] = (kl, kc)
            out[key] = _walk(loader, value_node, child_path, file, problems)
        return Node(out, line, col, path, keys=keys)
    if isinstance(node, yaml.SequenceNode):
        items = [
            _walk(loader, item, f"{path}[{i}]", file, problems) for i, item in enumerate(node.value)
        ]
        return Node(items, line, col, path)
    assert isinstance(node, yaml.ScalarNode)
    try:
        value = loader.construct_object(node, deep=True)
    except yaml.YAMLError as exc:
        problems.append(Problem(file, line, col, path, f"bad YAML value: {exc}"))
        value = node.value
    return Node(value, line, col, path, text=node.value, plain=node.style is None)
