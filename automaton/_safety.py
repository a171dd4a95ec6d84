"""The safety sections of a spec: ``hazards:``, ``requirements:`` and ``risk:``.

    hazards:
      H1: {description: ..., harm: ..., severity: serious}
    requirements:
      R1: {text: ..., hazards: [H1], control: protective measure}

    risk:
      probabilities: [improbable, remote, occasional, probable, frequent]  # least first
      matrix:                     # one row per severity, one risk level per probability
        negligible:   [low, low, low, low, medium]
        ...
      acceptable: [low]           # risk levels acceptable without further control
      per_task: [1.0e-4, 1.0e-3, 0.01, 0.1, 1]  # optional: each level's upper bound on the
                                  # probability per task, for the levels taskvet risk computes

Read by the loader's builder, whose helpers report every problem at FILE:LINE:COL.
"""

from __future__ import annotations

from collections.abc import Mapping
from fractions import Fraction
from typing import Protocol

from ._hints import closest, did_you_mean, show
from ._source import Node
from .model import (
    RISK_CONTROLS,
    SEVERITIES,
    Hazard,
    Requirement,
    RiskControl,
    RiskMatrix,
    Severity,
)


class _Builder(Protocol):
    def err(self, node: Node | str, message: str, offset: int = 0) -> None: ...
    def mapping(self, node: Node | None, what: str) -> dict[str, Node] | None: ...
    def keys(self, node: Node, allowed: tuple[str, ...], what: str) -> None: ...
    def listing(self, node: Node | None, what: str) -> list[Node]: ...
    def string(self, node: Node | None, what: str, *, required: bool = False) -> str | None: ...
    def identifier(self, key: str, node: Node, what: str) -> bool: ...
    def number(self, node: Node, what: str) -> Fraction | None: ...


def _near(word: str, options: tuple[str, ...] | list[str]) -> str:
    close = closest(word, options)
    return f" (did you mean {close!r}?)" if close else ""


def _words(
    b: _Builder, node: Node | None, parent: Node, what: str, *, distinct: bool = True
) -> list[str] | None:
    """A non-empty list of words (``distinct``: each once), or None after saying why not."""
    if node is None:
        b.err(parent, f"{what} is missing: write a list such as [low, medium, high]")
        return None
    items = b.listing(node, what)
    if not items:
        if node.kind == "list" or node.value is None:
            b.err(node, f"{what} must list at least one level")
        return None
    out: list[str] = []
    for item in items:
        if not isinstance(item.value, str) or not item.value.strip():
            b.err(item, f"{what}: a level is a word, got {item.value!r}")
            return None
        if distinct and item.value in out:
            b.err(item, f"{what} lists {item.value!r} twice")
            return None
        out.append(item.value)
    return out


def risk_matrix(b: _Builder, node: Node | None) -> RiskMatrix | None:
    """``risk: {probabilities, matrix, acceptable}``; None when absent or wrong."""
    if node is None:
        return None
    fields = b.mapping(node, "risk")
    if fields is None:
        return None
    b.keys(node, ("probabilities", "matrix", "acceptable", "per_task"), "risk")
    probabilities = _words(b, fields.get("probabilities"), node, "risk probabilities")
    rows = fields.get("matrix")
    levels: dict[str, tuple[str, ...]] = {}
    if rows is None:
        b.err(node, "risk needs 'matrix:' (one row of risk levels per severity)")
    else:
        given = b.mapping(rows, "risk matrix") or {}
        meant: set[str] = set()  # a misspelt severity is one mistake, not also a missing row
        for severity, row in given.items():
            if severity not in SEVERITIES:
                meant.add(closest(severity, SEVERITIES) or "")
                b.err(row, f"risk matrix: {severity!r} is not a severity"
                      f"{_near(severity, SEVERITIES)} (severities: {', '.join(SEVERITIES)})")
                continue
            words = _words(b, row, rows, f"risk matrix row {severity}", distinct=False)
            if words is None or probabilities is None:
                continue
            if len(words) != len(probabilities):
                b.err(row, f"risk matrix row {severity} has {len(words)} levels, one per "
                      f"probability needs {len(probabilities)} ({', '.join(probabilities)})")
                continue
            levels[severity] = tuple(words)
        missing = [s for s in SEVERITIES if s not in given and s not in meant]
        if given and missing:
            b.err(rows, f"risk matrix needs a row for every severity; missing: "
                  f"{', '.join(missing)}")
    known = sorted({w for row in levels.values() for w in row})
    acceptable = _words(b, fields.get("acceptable"), node, "risk acceptable")
    for item in b.listing(fields.get("acceptable"), "risk acceptable") if acceptable else []:
        if known and item.value not in known:
            b.err(item, f"risk acceptable: {item.value!r} is not a level of the matrix"
                  f"{_near(str(item.value), known)} (levels: {', '.join(known)})")
            acceptable = None
    bands = _per_task(b, fields.get("per_task"), probabilities)
    if (probabilities is None or acceptable is None or len(levels) != len(SEVERITIES)
            or bands is None):
        return None
    return RiskMatrix(tuple(probabilities), levels, tuple(acceptable), bands)


def _per_task(
    b: _Builder, node: Node | None, probabilities: list[str] | None
) -> tuple[float, ...] | None:
    """``per_task``: one upper bound per probability level, increasing, the last 1 (so every
    probability has a level); () when absent, None after saying why it is wrong."""
    if node is None:
        return ()
    what = "risk per_task"
    if node.value is None:
        b.err(node, f"{what} must list one upper bound per probability level")
        return None
    items = b.listing(node, what)
    if probabilities is None or node.kind != "list":
        return None  # the levels' or the list's problem is reported already
    if len(items) != len(probabilities):
        b.err(node, f"{what} has {len(items)} bounds; one per probability needs "
              f"{len(probabilities)} ({', '.join(probabilities)})")
        return None
    bounds: list[Fraction] = []
    previous = "0"
    for item, name in zip(items, probabilities, strict=True):
        value = b.number(item, f"{what} bound of {name}")
        if value is None:
            return None
        if not 0 < value <= 1 or (bounds and value <= bounds[-1]):
            b.err(item, f"{what} bound of {name} must be above the previous level's "
                  f"({previous}) and at most 1, got {item.text}")
            return None
        bounds.append(value)
        previous = str(item.text)
    if bounds[-1] != 1:
        b.err(items[-1], f"{what}: the last level ({probabilities[-1]}) must reach 1, so every "
              f"probability has a level, got {items[-1].text}")
        return None
    return tuple(float(x) for x in bounds)


def risk_control(b: _Builder, node: Node | None, what: str) -> RiskControl | None:
    """A requirement's ``control:``, one of :data:`RISK_CONTROLS` (None when absent)."""
    if node is None:
        return None
    for kind in RISK_CONTROLS:
        if node.kind == "scalar" and node.value == kind:
            return kind
    word = node.value if isinstance(node.value, str) else ""
    b.err(node, f"{what} control must be one of {', '.join(RISK_CONTROLS)}, got {node.value!r}"
          f"{_near(word, RISK_CONTROLS) if word else ''}")
    return None


def hazards(b: _Builder, node: Node | None) -> dict[str, Hazard]:
    """``hazards: {H1: {description, harm, severity}}``; severity from :data:`SEVERITIES`."""
    out: dict[str, Hazard] = {}
    for key, child in (b.mapping(node, "hazards") or {}).items():
        what = f"hazard {key}"
        if not b.identifier(key, child, "hazard"):
            continue
        fields = b.mapping(child, what)
        if fields is None:
            continue
        b.keys(child, ("description", "harm", "severity"), what)
        texts = {}
        for name in ("description", "harm"):
            if name not in fields:
                b.err(child, f"{what} needs '{name}:' (a sentence)")
            texts[name] = b.string(fields.get(name), f"{what} {name}", required=True)
        severity = _severity(b, fields.get("severity"), child, what)
        description, harm = texts["description"], texts["harm"]
        if description is not None and harm is not None and severity is not None:
            out[key] = Hazard(description, harm, severity)
    return out

def _severity(b: _Builder, node: Node | None, parent: Node, what: str) -> Severity | None:
    scale = ", ".join(SEVERITIES)
    if node is None:
        b.err(parent, f"{what} needs 'severity:' (one of {scale})")
        return None
    for level in SEVERITIES:
        if node.kind == "scalar" and node.value == level:
            return level
    word = node.value if isinstance(node.value, str) else ""
    b.err(
        node,
        f"{what} severity must be one of {scale}, got {show(node)}"
        f"{did_you_mean(word, SEVERITIES) if word else ''}",
    )
    return None

def requirements(
    b: _Builder, node: Node | None, hazards_node: Node | None, hazards: Mapping[str, Hazard]
) -> dict[str, Requirement]:
    """``requirements: {R1: {text, hazards: [H1, ...], control}}``; every hazard named must
    exist; ``control`` is the type of risk control (see :data:`RISK_CONTROLS`)."""
    out: dict[str, Requirement] = {}
    known = [k for k, _ in hazards_node.items()] if hazards_node is not None else []
    for key, child in (b.mapping(node, "requirements") or {}).items():
        what = f"requirement {key}"
        if not b.identifier(key, child, "requirement"):
            continue
        fields = b.mapping(child, what)
        if fields is None:
            continue
        b.keys(child, ("text", "hazards", "control"), what)
        control = risk_control(b, fields.get("control"), what)
        if "text" not in fields:
            b.err(child, f"{what} needs 'text:' (what must hold)")
        text = b.string(fields.get("text"), f"{what} text", required=True)
        names: list[str] = []
        ok = True
        hazards_node = fields.get("hazards")
        if hazards_node is None:
            b.err(child, f"{what} needs 'hazards: [H1, ...]' (the hazards it mitigates)")
            ok = False
        else:
            items = b.listing(hazards_node, f"{what} hazards")
            if not items:
                if hazards_node.kind == "list" or hazards_node.value is None:
                    b.err(hazards_node, f"{what} must name at least one hazard")
                ok = False
            for item in items:
                name = item.value
                if not isinstance(name, str):
                    b.err(item, f"{what}: a hazard is named by a string, got {show(item)}")
                    ok = False
                elif name not in known:
                    listed = ", ".join(known) or "none"
                    b.err(
                        item,
                        f"{what} names unknown hazard {name!r}{did_you_mean(name, known)} "
                        f"(hazards: {listed})",
                    )
                    ok = False
                elif name in names:
                    b.err(item, f"{what} names hazard {name!r} twice")
                    ok = False
                else:
                    names.append(name)
        if text is not None and ok and all(n in hazards for n in names):
            out[key] = Requirement(text, tuple(names), control)
    return out
