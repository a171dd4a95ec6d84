"""Properties of a spec: the ``properties:`` list, parsed and type-checked.

Each entry has a ``name``, one kind key, and optionally ``requirement`` and ``description``:

.. code-block:: yaml

    properties:
      - name: low_confidence_stops
        invariant: alpha <= T_l -> state == ERR and speed == 0
      - name: end_reachable
        reachable: state == End
      - name: error_on_the_same_tick
        response: {if: alpha <= T_l, then: state == ERR, within: 0 ticks}
      - name: release_before_autonomous_end
        precedence: {before: state == R, then: state == End and prev(state) == R}
      - name: errors_are_recovered        # unbounded, under the spec's assumptions
        leads_to: {if: state == ERR, then: "state in [I, GTR, G, GTT, R, End]"}
      - name: ui_entry_explained          # LTL with past operators (see verify.ltl)
        ltl: G (state == UI and not Y state == UI -> band > M_tol or Y state == ERR)

Expressions see the tick's inputs, the state, outputs and timers *after* the tick, parameters,
and ``prev(x)`` for the value of a state, output or timer on the previous tick (before the
first tick: the initial state, its outputs, timers at 0). ``within`` is ``N ticks`` or
``"X s"`` (a whole number of periods). ``assumptions:`` lists LTL formulas (strings, or
mappings with ``name`` and ``ltl``) that ``leads_to`` and ``ltl`` verdicts are checked under.

    >>> from automaton import load
    >>> props = parse_properties(load("specs/pick_and_place.yaml"))
    >>> sorted({p.kind for p in props})
    ['invariant', 'leads_to', 'ltl', 'precedence', 'reachable', 'response']
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Literal

from automaton import Spec, SpecError
from automaton import expr as ex
from automaton.analysis import per_spec, scope_of
from automaton.errors import Problem
from verify.logic.ltl import Atom, Binary, Unary, check_prev, expressions, parse_ltl

__all__ = [
    "KINDS",
    "Assumption",
    "Property",
    "parse_assumptions",
    "parse_properties",
    "property_expressions",
]

Kind = Literal["invariant", "reachable", "response", "leads_to", "precedence", "ltl"]
KINDS: tuple[str, ...] = ("invariant", "reachable", "response", "leads_to", "precedence", "ltl")
_PARTS: dict[str, tuple[str, ...]] = {
    "invariant": ("",),
    "reachable": ("",),
    "response": ("if", "then"),
    "leads_to": ("if", "then"),
    "precedence": ("before", "then"),
}
_WITHIN = re.compile(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*(ticks?|s)\s*\Z")


@dataclass(frozen=True, slots=True)
class Property:
    """One property: ``parts`` maps ``""`` (invariant, reachable) or ``if``/``then``/``before``
    to its expression."""

    name: str
    kind: Kind
    parts: Mapping[str, ex.Expr]
    texts: Mapping[str, str]
    path: str
    within: int | None = None  # ticks, for response
    requirement: str | None = None
    description: str = ""
    line: int = field(default=0, compare=False)
    formula: Any = None  # the LTL formula (verify.ltl) for ltl and leads_to


@dataclass(frozen=True, slots=True)
class Assumption:
    """An environment assumption in LTL, under which liveness verdicts are checked."""

    name: str
    text: str
    formula: Any


def property_expressions(p: Property | Assumption) -> list[ex.Expr]:
    """The expressions a property (or an assumption) evaluates on ticks."""
    out: list[ex.Expr] = list(getattr(p, "parts", {}).values())
    if getattr(p, "formula", None) is not None:
        out += expressions(p.formula)
    return out



def _within(value: Any, spec: Spec) -> tuple[int | None, str | None]:
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return value, None
    text = str(value)
    m = _WITHIN.match(text) if isinstance(value, str) else None
    if m is None:
        return None, (
            f"within must be a number of ticks ('5 ticks') or seconds ('2.1 s'), got {value!r}"
        )
    amount, unit = Fraction(m.group(1)), m.group(2)
    ticks = amount if unit.startswith("tick") else amount / spec.period
    if ticks.denominator != 1:
        what = "ticks" if unit.startswith("tick") else f"{float(spec.period)} s ticks"
        return None, f"within {text!r} is not a whole number of {what}"
    return int(ticks), None


def parse_properties(spec: Spec) -> tuple[Property, ...]:
    """The spec's properties, typed; :class:`~automaton.SpecError` lists every problem."""
    result: tuple[Property, ...] = per_spec("properties", spec, _parse_properties)
    return result


def _parse_properties(spec: Spec) -> tuple[Property, ...]:
    problems: list[Problem] = []
    out: list[Property] = []
    scope = scope_of(spec, outputs=True)
    seen: dict[str, int] = {}
    requirements = set(spec.requirements)
    for index, raw in enumerate(spec.properties):
        path = f"$.properties[{index}]"

        def err(where: str, message: str, offset: int = 0) -> None:
            problems.append(spec.source.problem(where, message, offset))

        if not isinstance(raw, dict):
            err(path, f"a property must be a mapping with a name and a kind, got {raw!r}")
            continue
        name = raw.get("name")
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_\-]*", name):
            err(
                f"{path}.name" if "name" in raw else path,
                "a property needs a name (letters, digits, _ and -), e.g. 'name: end_reachable'",
            )
            continue
        if name in seen:
            err(f"{path}.name", f"duplicate property name {name!r} (also property {seen[name]})")
            continue
        seen[name] = index
        kinds = [k for k in KINDS if k in raw]
        unknown = [k for k in raw if k not in (*KINDS, "name", "requirement", "description")]
        for key in unknown:
            err(
                f"{path}.{key}",
                f"unknown key {key!r} in property {name} (kinds: {', '.join(KINDS)})",
            )
        if len(kinds) != 1:
            err(
                path,
                f"property {name} needs exactly one kind of {', '.join(KINDS)}, "
                f"got {', '.join(kinds) or 'none'}",
            )
            continue
        kind = kinds[0]
        requirement = raw.get("requirement")
        if requirement is not None and (
            not isinstance(requirement, str) or requirement not in requirements
        ):
            known = ", ".join(sorted(requirements)) or "none"
            err(
                f"{path}.requirement",
                f"property {name} names unknown requirement {requirement!r} (requirements: "
                f"{known})",
            )
        body = raw[kind]
        if kind == "ltl":
            formula = _formula(spec, body, f"{path}.ltl", err)
            if formula is not None:
                node = spec.source.node(path)
                desc = raw.get("description")
                out.append(
                    Property(
                        name=name,
                        kind="ltl",
                        parts={},
                        texts={"": str(body)},
                        path=path,
                        requirement=requirement if isinstance(requirement, str) else None,
                        description=desc if isinstance(desc, str) else "",
                        line=node.line if node is not None else 0,
                        formula=formula,
                    )
                )
            continue
        parts: dict[str, ex.Expr] = {}
        texts: dict[str, str] = {}
        within: int | None = None
        keys = _PARTS[kind]
        if keys == ("",):
            items = [("", body, f"{path}.{kind}")]
        elif not isinstance(body, dict):
            err(f"{path}.{kind}", f"{kind} needs a mapping with {', '.join(keys)}")
            continue
        else:
            allowed = (*keys, "within") if kind == "response" else keys
            for key in body:
                if key not in allowed:
                    err(
                        f"{path}.{kind}.{key}",
                        f"unknown key {key!r} in {kind} (expected {', '.join(allowed)})",
                    )
            items = []
            for key in keys:
                if key not in body:
                    err(f"{path}.{kind}", f"{kind} of {name} needs '{key}'")
                else:
                    items.append((key, body[key], f"{path}.{kind}.{key}"))
            if kind == "response":
                if "within" not in body:
                    err(f"{path}.{kind}", "response needs 'within: N ticks' or 'within: X s'")
                else:
                    within, problem = _within(body["within"], spec)
                    if problem:
                        err(f"{path}.{kind}.within", problem)
        ok = True
        for key, value, where in items:
            text = "true" if value is True else "false" if value is False else str(value)
            if value is None or isinstance(value, dict | list):
                err(where, f"{kind} needs an expression, got {value!r}")
                ok = False
                continue
            try:
                tree = ex.parse(text)
                ex.check(tree, scope, functions=frozenset({"prev"}))
                check_prev(tree, spec)
            except ex.ExprError as exc:
                err(where, f"{exc.message} (in {text!r})", exc.offset)
                ok = False
                continue
            parts[key] = tree
            texts[key] = text
        if not ok or len(parts) != len(keys):
            continue
        if kind == "response" and within is None:
            continue
        node = spec.source.node(path)
        desc = raw.get("description")
        formula = None
        if kind == "leads_to":
            formula = Unary(
                "G",
                Binary(
                    "->",
                    Atom(texts["if"], parts["if"]),
                    Unary("F", Atom(texts["then"], parts["then"])),
                ),
            )
        out.append(
            Property(
                name=name,
                kind=kind,  # type: ignore[arg-type]
                parts=parts,
                texts=texts,
                path=path,
                within=within,
                requirement=requirement if isinstance(requirement, str) else None,
                description=desc if isinstance(desc, str) else "",
                line=node.line if node is not None else 0,
                formula=formula,
            )
        )
    if problems:
        raise SpecError(problems)
    return tuple(out)


def _formula(spec: Spec, body: Any, where: str, err: Any) -> Any:
    if not isinstance(body, str):
        err(where, f"an LTL formula must be a string, got {body!r}")
        return None
    try:
        return parse_ltl(body, spec)
    except ex.ExprError as exc:
        err(where, f"{exc.message} (in {body!r})", exc.offset)
        return None


def parse_assumptions(spec: Spec) -> tuple[Assumption, ...]:
    """``assumptions:``: LTL strings, or mappings with ``name``, ``ltl`` and ``description``."""
    result: tuple[Assumption, ...] = per_spec("assumptions", spec, _parse_assumptions)
    return result


def _parse_assumptions(spec: Spec) -> tuple[Assumption, ...]:
    problems: list[Problem] = []
    out: list[Assumption] = []
    for index, raw in enumerate(spec.assumptions):
        path = f"$.assumptions[{index}]"

        def err(where: str, message: str, offset: int = 0) -> None:
            problems.append(spec.source.problem(where, message, offset))

        if isinstance(raw, str):
            name, text, where = f"A{index + 1}", raw, path
        elif isinstance(raw, dict) and isinstance(raw.get("ltl"), str):
            name = str(raw.get("name", f"A{index + 1}"))
            text, where = raw["ltl"], f"{path}.ltl"
        else:
            err(path, "an assumption is an LTL string, or a mapping with name and ltl")
            continue
        formula = _formula(spec, text, where, err)
        if formula is not None:
            out.append(Assumption(name, text, formula))
    if problems:
        raise SpecError(problems)
    return tuple(out)
