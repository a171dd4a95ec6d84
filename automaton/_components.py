"""``components:`` and ``variables:``: the automata of a spec as written, read one component
at a time, ordered by what each reads, and composed into the one automaton every back end
reads (:mod:`automaton._compose`).

A component's expressions name its own states, timers and variables as written (``state``,
``hold``, ``n``) and another component's with its name first (``gate.state``, ``train.n``,
``plant.at_goal``); ``prev(x)`` is the value on the tick before. Reading another component's
value of the same tick makes it step first; a cycle of such reads is an error that names it.
"""

from __future__ import annotations

from collections.abc import Mapping
from fractions import Fraction
from types import MappingProxyType
from typing import NamedTuple, Protocol

from . import expr as ex
from ._compose import CompositionError, compose
from ._hints import did_you_mean, show
from ._scope import make_scope, type_of
from ._source import Node
from .model import (
    BoolDomain,
    Component,
    Domain,
    EnumDomain,
    Input,
    Output,
    Parameter,
    RealDomain,
    State,
    Timer,
    Transition,
    Update,
    Value,
    Variable,
)

__all__ = ["Automaton", "read_components"]

COMPONENT_KEYS = (
    "description", "environment", "choice", "variables", "timers", "outputs", "states",
    "on_invalid", "transitions",
)
_AUTOMATON_KEYS = (
    "states", "transitions", "timers", "outputs", "on_invalid", "variables", "environment",
    "choice",
)


class Automaton(NamedTuple):
    """What the loader makes of a spec's automaton part, composed or not."""

    inputs: Mapping[str, Input]
    outputs: Mapping[str, Output]
    timers: Mapping[str, Timer]
    states: Mapping[str, State]
    on_invalid: str | None
    transitions: list[Transition] | tuple[Transition, ...]
    components: tuple[Component, ...]
    places: Mapping[str, tuple[str, ...]]
    feeds: Mapping[str, tuple[str, str]]


class _Builder(Protocol):
    base: str
    fed: dict[str, Node]

    def err(self, node: Node | str, message: str, offset: int = 0) -> None: ...
    def mapping(self, node: Node | None, what: str) -> dict[str, Node] | None: ...
    def keys(self, node: Node, allowed: tuple[str, ...], what: str) -> None: ...
    def identifier(self, key: str, node: Node, what: str) -> bool: ...
    def string(self, node: Node | None, what: str, *, required: bool = False) -> str | None: ...
    def domain(
        self, node: Node, what: str, *, allow_default: bool
    ) -> tuple[Domain, Value | None] | None: ...
    def constant(self, node: Node, domain: Domain, what: str) -> Value | None: ...
    def enum_domain(self, node: Node | None, parent: Node, what: str) -> EnumDomain | None: ...
    def number(self, node: Node, what: str) -> Fraction | None: ...
    def outputs(self, node: Node | None) -> dict[str, Output]: ...
    def timers(self, node: Node | None, scope: Mapping[str, ex.VarInfo]) -> dict[str, Timer]: ...
    def states(
        self, nodes: dict[str, Node] | None, names: tuple[str, ...],
        outputs: Mapping[str, Output], scope: Mapping[str, ex.VarInfo],
    ) -> dict[str, State]: ...
    def on_invalid(
        self, node: Node | None, names: tuple[str, ...], states: Mapping[str, State]
    ) -> str | None: ...
    def transitions(
        self, node: Node | None, states: tuple[str, ...], timers: Mapping[str, Timer],
        scope: Mapping[str, ex.VarInfo], *, component: bool = False,
    ) -> list[Transition]: ...
    def listing(self, node: Node | None, what: str) -> list[Node]: ...
    def expression(
        self, node: Node | None, scope: Mapping[str, ex.VarInfo], what: str,
        want: ex.Type = "bool", functions: frozenset[str] = frozenset(),
    ) -> tuple[ex.Expr, str] | None: ...


class _Declared(NamedTuple):
    """A component's names, read before any expression is (others' expressions use them)."""

    name: str
    node: Node
    base: str
    states: tuple[str, ...]
    outputs: dict[str, Output]
    variables: dict[str, Variable]
    timer_names: tuple[str, ...]


def read_components(
    b: _Builder, root: Node, top: dict[str, Node], parameters: Mapping[str, Parameter],
    inputs: dict[str, Input],
) -> Automaton:
    """The composed automaton of ``components:`` (or of one automaton with ``variables:``)."""
    return _Reader(b, parameters, inputs).read(root, top)


class _Reader:
    def __init__(
        self, b: _Builder, parameters: Mapping[str, Parameter], inputs: dict[str, Input]
    ) -> None:
        self.b = b
        self.parameters = parameters
        self.inputs = dict(inputs)
        self.feeds: dict[str, tuple[str, str]] = {}

    def read(self, root: Node, top: dict[str, Node]) -> Automaton:
        b = self.b
        if "components" in top:
            for key in _AUTOMATON_KEYS:
                if key in top:
                    b.err(top[key], f"with 'components:', {key} belong to a component: move "
                          f"them under components.NAME.{key}")
            nodes = b.mapping(top["components"], "components") or {}
            if not nodes and top["components"].kind == "mapping":
                b.err(top["components"], "components: name at least one component")
            named = [(k, v, f"$.components.{k}") for k, v in nodes.items()
                     if b.identifier(k, v, "component")]
            qualified = True
        else:
            named = [("main", root, "$")]
            qualified = False
        declared = [self._declare(n, node, base) for n, node, base in named]
        self._feeds(declared)
        comps = [self._component(d, declared, qualified) for d in declared]
        b.base = "$"
        if any(c is None for c in comps):
            return _nothing(self.inputs)
        ordered = self._ordered([c for c in comps if c is not None], declared)
        if ordered is None:
            return _nothing(self.inputs)
        try:
            got = compose(ordered, self.inputs, self.parameters, self.feeds)
        except CompositionError as exc:
            b.err("$.components" if qualified else "$", str(exc))
            return _nothing(self.inputs)
        return Automaton(got.inputs, got.outputs, got.timers, got.states, got.on_invalid,
                         got.transitions, tuple(ordered), got.places, dict(self.feeds))

    # ------------------------------------------------------------------ names

    def _declare(self, name: str, node: Node, base: str) -> _Declared:
        b = self.b
        b.base = base
        fields = b.mapping(node, f"component {name}") or {}
        if base != "$":
            b.keys(node, COMPONENT_KEYS, f"component {name}")
        states_node = b.mapping(fields.get("states"), "states")
        if "states" not in fields:
            b.err(node if base != "$" else "$", f"component {name} needs 'states:'"
                  if base != "$" else "missing key 'states'")
        states = tuple(k for k, v in (states_node or {}).items() if b.identifier(k, v, "state"))
        timers = tuple(b.mapping(fields.get("timers"), "timers") or {})
        return _Declared(name, node, base, states, b.outputs(fields.get("outputs")),
                         self._variables(fields.get("variables")), timers)

    def _variables(self, node: Node | None) -> dict[str, Variable]:
        b = self.b
        out: dict[str, Variable] = {}
        for key, child in (b.mapping(node, "variables") or {}).items():
            if not b.identifier(key, child, "variable"):
                continue
            got = self._variable(key, child)
            if got is not None:
                out[key] = got
        return out

    def _variable(self, key: str, node: Node) -> Variable | None:
        b = self.b
        what = f"variable {key}"
        fields = b.mapping(node, what)
        if fields is None:
            return None
        if "initial" not in fields:
            b.err(node, f"{what} needs 'initial:' (its value before the first tick)")
            return None
        kind = fields.get("type")
        if kind is not None and kind.value == "int":
            b.keys(node, ("type", "min", "max", "initial", "description"), what)
            bounds = [b.number(fields[k], f"{what} {k}") if k in fields else None
                      for k in ("min", "max")]
            if any(k not in fields for k in ("min", "max")):
                b.err(node, f"{what}: an int needs 'min:' and 'max:' (its values are exact, "
                      "so the range is finite)")
                return None
            lo, hi = bounds
            if lo is None or hi is None:
                return None
            if lo.denominator != 1 or hi.denominator != 1 or lo > hi:
                b.err(node, f"{what}: min and max must be integers with min <= max")
                return None
            domain: Domain = RealDomain(float(lo), float(hi))
            initial = b.number(fields["initial"], f"{what} initial")
            if initial is None:
                return None
            if initial.denominator != 1 or not lo <= initial <= hi:
                b.err(fields["initial"], f"{what}: initial must be an integer in [{lo}, {hi}]")
                return None
            desc = b.string(fields.get("description"), "description") or ""
            return Variable(key, domain, float(initial), desc)
        if kind is None or kind.value not in ("bool", "enum"):
            b.err(kind if kind is not None else node,
                  f"{what} needs a type: int, bool or enum"
                  + (f", got {show(kind)}" if kind is not None else ""))
            return None
        b.keys(node, ("type", "initial", "description")
               + (("values",) if kind.value == "enum" else ()), what)
        values: Domain | None = (BoolDomain() if kind.value == "bool"
                                 else b.enum_domain(fields.get("values"), node, what))
        if values is None:
            return None
        value = b.constant(fields["initial"], values, f"{what} initial")
        if value is None:
            return None
        desc = b.string(fields.get("description"), "description") or ""
        return Variable(key, values, value, desc)

    def _feeds(self, declared: list[_Declared]) -> None:
        b = self.b
        by_name = {d.name: d for d in declared}
        for key, node in b.fed.items():
            given = b.mapping(node, f"input {key}") or {}
            source = given["from"]
            text = source.value if isinstance(source.value, str) else ""
            comp, _, out = text.partition(".")
            d = by_name.get(comp)
            if d is None or not out or (out not in d.outputs and out not in d.variables):
                b.err(source, f"input {key}: 'from' must name a component's output as "
                      f"COMPONENT.OUTPUT, got {show(source)}"
                      + (did_you_mean(comp, list(by_name)) if d is None else ""))
                continue
            for k, child in given.items():
                if k not in ("from", "description"):
                    b.err(child, f"input {key} takes its type from {text}; remove '{k}'")
            domain = d.outputs[out].domain if out in d.outputs else d.variables[out].domain
            desc = b.string(given.get("description"), "description") or f"from {text}"
            self.inputs[key] = Input(key, domain, None, desc)
            self.feeds[key] = (comp, out)

    # ------------------------------------------------------------------ one component

    def _scope(
        self, d: _Declared, declared: list[_Declared], timers: Mapping[str, Timer] | None,
        qualified: bool,
    ) -> dict[str, ex.VarInfo]:
        scope = make_scope(d.states, self.parameters, self.inputs, timers)
        for v in d.variables.values():
            scope[v.name] = ex.VarInfo("output", type_of(v.name, v.domain))
        if not qualified:
            return scope
        for other in declared:
            if other.name == d.name:
                continue
            scope[f"{other.name}.state"] = ex.VarInfo(
                "output", ex.EnumType(f"{other.name}.state", other.states)
            )
            for o in other.outputs.values():
                real = isinstance(o.domain, RealDomain)
                scope[f"{other.name}.{o.name}"] = ex.VarInfo("output", type_of(o.name, o.domain),
                                                             real)
            for v in other.variables.values():
                scope[f"{other.name}.{v.name}"] = ex.VarInfo("output", type_of(v.name, v.domain))
            for t in other.timer_names:
                scope[f"{other.name}.{t}"] = ex.VarInfo("timer", "num")
        return scope

    def _component(
        self, d: _Declared, declared: list[_Declared], qualified: bool
    ) -> Component | None:
        b = self.b
        b.base = d.base
        fields = b.mapping(d.node, f"component {d.name}") or {}
        timers = b.timers(fields.get("timers"), self._scope(d, declared, None, qualified))
        scope = self._scope(d, declared, timers, qualified)
        environment = self._flag(fields, "environment")
        choice = self._choice(fields.get("choice"))
        states = b.states(b.mapping(fields.get("states"), "states"), d.states, d.outputs, scope)
        on_invalid = (
            None if environment and "on_invalid" not in fields
            else b.on_invalid(fields.get("on_invalid"), d.states, states)
        )
        transitions = b.transitions(fields.get("transitions"), d.states, timers, scope,
                                    component=True)
        updates = self._updates(fields.get("transitions"), transitions, d, scope)
        if choice and not environment:
            b.err(fields["choice"], f"component {d.name}: 'choice: any' is for environment "
                  "components (a supervisor that ships must be deterministic)")
        if not states or (on_invalid is None and not environment) or updates is None:
            return None
        desc = b.string(fields.get("description"), "description") or ""
        return Component(
            d.name, MappingProxyType(states), MappingProxyType(timers),
            MappingProxyType(d.outputs), MappingProxyType(d.variables), tuple(updates),
            on_invalid, environment, choice, desc, qualified,
        )

    def _flag(self, fields: dict[str, Node], key: str) -> bool:
        node = fields.get(key)
        if node is None:
            return False
        if not isinstance(node.value, bool):
            self.b.err(node, f"{key} must be true or false, got {show(node)}")
            return False
        return bool(node.value)

    def _choice(self, node: Node | None) -> bool:
        if node is None:
            return False
        if node.value in ("first", "any"):
            return bool(node.value == "any")
        self.b.err(node, f"choice must be 'first' (the first enabled transition fires, the "
                   f"default) or 'any' (any enabled one may), got {show(node)}")
        return False

    def _updates(
        self, node: Node | None, transitions: list[Transition], d: _Declared,
        scope: Mapping[str, ex.VarInfo],
    ) -> list[Update] | None:
        b = self.b
        items = b.listing(node, "transitions")
        by_index = {t.index: t for t in transitions}
        out: list[Update] = []
        ok = True
        for index, child in enumerate(items):
            t = by_index.get(index)
            sets = child.value.get("set") if child.kind == "mapping" else None
            got = self._sets(sets, d, scope) if sets is not None else ()
            if got is None:
                ok = False
            elif t is not None:
                out.append(Update(t, got))
        return out if ok else None

    def _sets(
        self, node: Node, d: _Declared, scope: Mapping[str, ex.VarInfo]
    ) -> tuple[tuple[str, ex.Expr, str], ...] | None:
        b = self.b
        out = []
        ok = True
        for var, child in (b.mapping(node, "set") or {}).items():
            v = d.variables.get(var)
            if v is None:
                b.err(child, f"set: unknown variable {var!r}"
                      f"{did_you_mean(var, list(d.variables))} (a transition sets its own "
                      "component's variables)")
                ok = False
                continue
            got = b.expression(child, scope, f"set {var}", want=type_of(var, v.domain),
                               functions=frozenset({"prev"}))
            if got is None:
                ok = False
                continue
            out.append((var, got[0], got[1]))
        return tuple(out) if ok else None

    # ------------------------------------------------------------------ order

    def _ordered(
        self, comps: list[Component], declared: list[_Declared]
    ) -> list[Component] | None:
        """Components in stepping order: each after those whose same-tick values it reads."""
        reads = {c.name: self._reads(c) for c in comps}
        order: list[Component] = []
        done: set[str] = set()
        pending = list(comps)
        while pending:
            ready = [c for c in pending if reads[c.name] <= done | {c.name}]
            if not ready:
                cycle = _cycle({c.name: reads[c.name] - {c.name} for c in pending})
                self.b.err("$.components", "components read each other's values of the same "
                           f"tick in a cycle: {' -> '.join(cycle)}; read one of them as "
                           "prev(...) (its value on the tick before)")
                return None
            order.append(ready[0])
            done.add(ready[0].name)
            pending.remove(ready[0])
        return order

    def _reads(self, c: Component) -> set[str]:
        """The components whose same-tick values ``c``'s guards and updates read."""
        names = set(self.feeds)
        out: set[str] = set()
        exprs = [u.transition.when for u in c.updates]
        exprs += [e for u in c.updates for _, e, _ in u.sets]
        for e in exprs:
            for n in _now_names(e):
                head, _, tail = n.partition(".")
                if tail:
                    out.add(head)
                elif n in names:
                    out.add(self.feeds[n][0])
        return out


def _now_names(node: ex.Expr) -> set[str]:
    """The names ``node`` reads outside ``prev(...)``."""
    if isinstance(node, ex.Call) and node.func == "prev":
        return set()
    if isinstance(node, ex.Name):
        return {node.id}
    out: set[str] = set()
    for child in ex.children(node):
        out |= _now_names(child)
    return out


def _cycle(edges: Mapping[str, set[str]]) -> list[str]:
    """One cycle of ``edges`` (every node in it has an edge), its first node repeated last."""
    start = next(iter(edges))
    path = [start]
    while True:
        nxt = sorted(n for n in edges[path[-1]] if n in edges)[0]
        if nxt in path:
            return [*path[path.index(nxt):], nxt]
        path.append(nxt)


def _nothing(inputs: Mapping[str, Input]) -> Automaton:
    return Automaton(inputs, {}, {}, {}, None, [], (), {}, {})

