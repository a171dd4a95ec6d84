"""Properties of a spec: the ``properties:`` list, parsed and type-checked.

Each entry has a ``name``, one kind key, and optionally ``requirement`` and ``description``:

.. code-block:: yaml

    properties:
      - name: low_confidence_stops
        invariant: alpha <= T_l -> state == ERR and speed == 0
      - name: end_reachable
        reachable: state == End
      - name: autonomous_end_reachable   # no tick before End in ERR or UI
        reachable: {target: state == End, avoiding: "state in [ERR, UI]"}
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
mappings with ``name`` and ``ltl``; a string's name is ``A1``, ``A2``... by its place). A
property of any kind may list the names of those it is checked under (``assumptions: [a, b]``,
see :func:`assumptions_of`); without the key ``leads_to`` and ``ltl`` are checked under all of
them and the other kinds under none.

    >>> from automaton import load
    >>> props = parse_properties(load("specs/pick_and_place.yaml"))
    >>> sorted({p.kind for p in props})
    ['invariant', 'leads_to', 'ltl', 'precedence', 'reachable', 'response']
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Literal, NamedTuple

from automaton import Spec, SpecError
from automaton import expr as ex
from automaton.analysis import did_you_mean, over_product, per_spec, scope_of
from automaton.errors import Problem
from verify.logic.ltl import Atom, Binary, Unary, check_prev, expressions, parse_ltl

__all__ = [
    "KINDS",
    "Assumption",
    "Property",
    "assumption_names",
    "assumptions_of",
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
_COMMON_KEYS = ("name", "requirement", "description", "assumptions", "include_initial")
_WITHIN = re.compile(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*(ticks?|s)\s*\Z")


@dataclass(frozen=True, slots=True)
class Property:
    """One property: ``parts`` maps ``""`` (invariant, reachable) or ``if``/``then``/``before``
    to its expression; a reachable property may add ``avoiding`` (no earlier tick may
    satisfy it)."""

    name: str
    kind: Kind
    parts: Mapping[str, ex.Expr]
    texts: Mapping[str, str]
    path: str
    within: int | None = None  # ticks, for response
    requirement: str | None = None
    description: str = ""
    line: int = field(default=0, compare=False)
    formula: Any = None  # the LTL formula (verify.logic.ltl) for ltl and leads_to
    assumptions: tuple[str, ...] | None = None  # the names it lists; None: the key is absent
    # Judged from the initial configuration on (a tick before the first sample), not from
    # the first sample's tick.
    include_initial: bool = False


@dataclass(frozen=True, slots=True)
class Assumption:
    """An environment assumption in LTL, under which liveness verdicts are checked."""

    name: str
    text: str
    formula: Any


TEMPORAL_KINDS = ("leads_to", "ltl")


def assumptions_of(p: Property, assumptions: Sequence[Assumption]) -> tuple[Assumption, ...]:
    """The assumptions ``p`` is checked under: those it names, in its order; without the key,
    all of the spec's for ``leads_to`` and ``ltl``, none for the other kinds."""
    if p.assumptions is None:
        return tuple(assumptions) if p.kind in TEMPORAL_KINDS else ()
    return tuple(a for name in p.assumptions for a in assumptions if a.name == name)


def assumption_names(spec: Spec) -> tuple[str, ...]:
    """The name of each of the spec's assumptions, in order (``A<k>`` where none is given),
    read from the spec as written."""
    out = []
    for index, raw in enumerate(spec.assumptions):
        name = raw.get("name") if isinstance(raw, dict) else None
        out.append(f"A{index + 1}" if name is None else str(name))
    return tuple(out)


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
    reader = _PropertyReader(spec)
    out = [p for index, raw in enumerate(spec.properties) if (p := reader.read(index, raw))]
    if reader.problems:
        raise SpecError(reader.problems)
    return tuple(out)


class _Header(NamedTuple):
    """What every kind of property has."""

    name: str
    path: str
    requirement: str | None
    description: str
    line: int
    assumptions: tuple[str, ...] | None
    include_initial: bool

    def property(
        self,
        *,
        kind: str,
        parts: dict[str, ex.Expr],
        texts: dict[str, str],
        formula: Any,
        within: int | None = None,
    ) -> Property:
        return Property(
            name=self.name,
            kind=kind,  # type: ignore[arg-type]
            parts=parts,
            texts=texts,
            path=self.path,
            within=within,
            requirement=self.requirement,
            description=self.description,
            line=self.line,
            formula=formula,
            assumptions=self.assumptions,
            include_initial=self.include_initial,
        )


class _PropertyReader:
    """Reads ``properties:`` one entry at a time, collecting every problem with its place."""

    def __init__(self, spec: Spec) -> None:
        self.spec = spec
        self.problems: list[Problem] = []
        self.scope = scope_of(spec, outputs=True)
        self.seen: dict[str, int] = {}
        self.requirements = set(spec.requirements)
        self.assumption_names = assumption_names(spec)

    def err(self, where: str, message: str, offset: int = 0) -> None:
        self.problems.append(self.spec.source.problem(where, message, offset))

    def read(self, index: int, raw: Any) -> Property | None:
        path = f"$.properties[{index}]"
        if not isinstance(raw, dict):
            self.err(path, f"a property must be a mapping with a name and a kind, got {raw!r}")
            return None
        name = self._name(index, path, raw)
        if name is None:
            return None
        kind = self._kind(path, name, raw)
        if kind is None:
            return None
        requirement = self._requirement(path, name, raw)
        node = self.spec.source.node(path)
        desc = raw.get("description")
        common = _Header(
            name=name,
            path=path,
            requirement=requirement,
            description=desc if isinstance(desc, str) else "",
            line=node.line if node is not None else 0,
            assumptions=self._assumptions(path, name, raw),
            include_initial=self._include_initial(path, name, raw),
        )
        if kind == "ltl":
            formula = _formula(self.spec, raw[kind], f"{path}.ltl", self.err)
            if formula is None:
                return None
            text = {"": str(raw[kind])}
            got: Property | None = common.property(
                kind="ltl", parts={}, texts=text, formula=formula
            )
        else:
            got = self._parts_property(path, name, kind, raw[kind], common)
        return got

    def _include_initial(self, path: str, name: str, raw: dict[str, Any]) -> bool:
        """``include_initial: true``: the initial configuration is judged too."""
        given = raw.get("include_initial", False)
        if not isinstance(given, bool):
            self.err(f"{path}.include_initial", f"property {name}: include_initial must be "
                     f"true or false, got {given!r}")
            return False
        return given

    def _name(self, index: int, path: str, raw: dict[str, Any]) -> str | None:
        name = raw.get("name")
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_\-]*", name):
            self.err(
                f"{path}.name" if "name" in raw else path,
                "a property needs a name (letters, digits, _ and -), e.g. 'name: end_reachable'",
            )
            return None
        if name in self.seen:
            also = self.seen[name]
            self.err(f"{path}.name", f"duplicate property name {name!r} (also property {also})")
            return None
        self.seen[name] = index
        return name

    def _kind(self, path: str, name: str, raw: dict[str, Any]) -> str | None:
        kinds = [k for k in KINDS if k in raw]
        unknown = [k for k in raw if k not in (*KINDS, *_COMMON_KEYS)]
        for key in unknown:
            self.err(
                f"{path}.{key}",
                f"unknown key {key!r} in property {name} (kinds: {', '.join(KINDS)})",
            )
        if len(kinds) != 1:
            self.err(
                path,
                f"property {name} needs exactly one kind of {', '.join(KINDS)}, "
                f"got {', '.join(kinds) or 'none'}",
            )
            return None
        return kinds[0]

    def _requirement(self, path: str, name: str, raw: dict[str, Any]) -> str | None:
        requirement = raw.get("requirement")
        if requirement is not None and (
            not isinstance(requirement, str) or requirement not in self.requirements
        ):
            known = ", ".join(sorted(self.requirements)) or "none"
            self.err(
                f"{path}.requirement",
                f"property {name} names unknown requirement {requirement!r} (requirements: "
                f"{known})",
            )
        return requirement if isinstance(requirement, str) else None

    def _assumptions(self, path: str, name: str, raw: dict[str, Any]) -> tuple[str, ...] | None:
        """``assumptions: [NAME, ...]``: names of the spec's assumptions, each once."""
        if "assumptions" not in raw:
            return None
        given = raw["assumptions"]
        where = f"{path}.assumptions"
        if not isinstance(given, list):
            self.err(where, f"property {name}: assumptions must be a list of assumption names "
                     f"(e.g. 'assumptions: [{self.assumption_names[0]}]')"
                     if self.assumption_names else f"property {name}: assumptions must be a "
                     "list of the names of the spec's assumptions")
            return None
        out: list[str] = []
        known = self.assumption_names
        for k, item in enumerate(given):
            if isinstance(item, str) and item in known:
                if item in out:
                    self.err(f"{where}[{k}]", f"property {name} names assumption {item!r} twice")
                out.append(item)
                continue
            listed = ", ".join(known) or "none: add them under 'assumptions:'"
            hint = did_you_mean(item, known) if isinstance(item, str) else ""
            self.err(f"{where}[{k}]", f"property {name} names unknown assumption {item!r}"
                     f"{hint} (assumptions: {listed})")
        return tuple(dict.fromkeys(out))

    def _parts_property(
        self, path: str, name: str, kind: str, body: Any, common: _Header
    ) -> Property | None:
        keys = _PARTS[kind]
        read = self._items(path, name, kind, body)
        if read is None:
            return None
        items, within = read
        parts: dict[str, ex.Expr] = {}
        texts: dict[str, str] = {}
        ok = True
        for key, value, where in items:
            parsed = self._expression(kind, value, where)
            if parsed is None:
                ok = False
                continue
            parts[key], texts[key] = parsed
        if not ok or any(key not in parts for key in keys):
            return None
        if kind == "response" and within is None:
            return None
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
        return common.property(
            kind=kind, parts=parts, texts=texts, within=within, formula=formula
        )

    def _items(
        self, path: str, name: str, kind: str, body: Any
    ) -> tuple[list[tuple[str, Any, str]], int | None] | None:
        """The (part, value, where) of each part of the property, and its ``within``."""
        keys = _PARTS[kind]
        if kind == "reachable" and isinstance(body, dict):
            return self._constrained_reachable(path, name, body), None
        if keys == ("",):
            return [("", body, f"{path}.{kind}")], None
        if not isinstance(body, dict):
            self.err(f"{path}.{kind}", f"{kind} needs a mapping with {', '.join(keys)}")
            return None
        allowed = (*keys, "within") if kind == "response" else keys
        for key in body:
            if key not in allowed:
                self.err(
                    f"{path}.{kind}.{key}",
                    f"unknown key {key!r} in {kind} (expected {', '.join(allowed)})",
                )
        items = []
        for key in keys:
            if key not in body:
                self.err(f"{path}.{kind}", f"{kind} of {name} needs '{key}'")
            else:
                items.append((key, body[key], f"{path}.{kind}.{key}"))
        within: int | None = None
        if kind == "response":
            if "within" not in body:
                self.err(f"{path}.{kind}", "response needs 'within: N ticks' or 'within: X s'")
            else:
                within, problem = _within(body["within"], self.spec)
                if problem:
                    self.err(f"{path}.{kind}.within", problem)
        return items, within

    def _constrained_reachable(
        self, path: str, name: str, body: dict[str, Any]
    ) -> list[tuple[str, Any, str]]:
        """``reachable: {target, avoiding}``: the target's part is ``""`` as in the short form."""
        where = f"{path}.reachable"
        for key in body:
            if key not in ("target", "avoiding"):
                self.err(
                    f"{where}.{key}",
                    f"unknown key {key!r} in reachable (expected target, avoiding)",
                )
        items = [("", body["target"], f"{where}.target")] if "target" in body else []
        if not items:
            self.err(where, f"reachable of {name} needs 'target' (the condition to reach)")
        if "avoiding" in body:
            items.append(("avoiding", body["avoiding"], f"{where}.avoiding"))
        return items

    def _expression(self, kind: str, value: Any, where: str) -> tuple[ex.Expr, str] | None:
        text = "true" if value is True else "false" if value is False else str(value)
        if value is None or isinstance(value, dict | list):
            self.err(where, f"{kind} needs an expression, got {value!r}")
            return None
        try:
            tree = ex.parse(text)
            ex.check(tree, self.scope, functions=frozenset({"prev"}))
            check_prev(tree, self.spec)
        except ex.ExprError as exc:
            self.err(where, f"{exc.message} (in {text!r})", exc.offset)
            return None
        return over_product(tree, self.spec), text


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
