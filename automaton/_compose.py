"""Synchronous composition: the components of a spec as the one automaton every back end reads.

Every component steps on every tick, in the order of ``components`` (the loader derives it from
what each reads: a component that reads another's state, variables or outputs of the same tick
comes after it). A state of the product (a *place*) is the location of every component and the
value of every variable; only the places reachable from the initial one and from the
``on_invalid`` one are built. Within a component the first enabled transition fires, as in a
plain automaton; with ``choice: any`` a synthesized input ``NAME.choice`` picks among the
enabled ones, so that each is a possible successor (the checker quantifies over inputs).

A product transition is one option per component (a transition, or staying put), in
lexicographic order with staying last. The product's first-enabled rule then picks exactly the
combination the components' own first-enabled rules pick: an earlier combination that differs
first in component ``i`` is enabled whenever component ``i``'s earlier transition is (the later
components can always stay), so it is skipped only when that transition is disabled. Guards
are the conjunction of the chosen options, with every location, variable and same-tick value
substituted and folded away: what is left reads only inputs, timers and parameters.

Variables are exact (their values are part of the place). An update that leaves a variable's
range leads to a place of its own that never moves and whose built-in output
``variables_in_range`` is false; the loader adds an invariant on it, so ``check`` reports the
run that gets there.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from types import MappingProxyType

from . import expr as ex
from .model import (
    BoolDomain,
    Component,
    EnumDomain,
    Hold,
    Input,
    Output,
    OutputValue,
    Parameter,
    RealDomain,
    Spec,
    State,
    Timer,
    Transition,
    Update,
    Value,
)

__all__ = [
    "IN_RANGE", "Composed", "CompositionError", "component_moves", "compose", "over_places",
    "over_product", "places_where",
]

IN_RANGE = "variables_in_range"
"""The built-in output that is false only in the places an out-of-range update leads to."""

MAX_PLACES = 200_000
_Val = Fraction | bool | str  # a folded value: exact numbers, booleans, enum values


class CompositionError(Exception):
    """A component reads something it cannot read, or the product is too large; says which."""


@dataclass(frozen=True, slots=True)
class Composed:
    """The product automaton, in the plain automaton's terms."""

    inputs: Mapping[str, Input]
    timers: Mapping[str, Timer]
    outputs: Mapping[str, Output]
    states: Mapping[str, State]
    on_invalid: str
    transitions: tuple[Transition, ...]
    places: Mapping[str, tuple[str, ...]]


@dataclass(frozen=True, slots=True)
class _Place:
    locations: tuple[str, ...]
    values: tuple[tuple[_Val, ...], ...]  # per component, its variables in order
    in_range: bool = True


@dataclass(frozen=True, slots=True)
class _Option:
    """One component's move on one tick: its transition (None: it stays), the guard left
    after substitution, the location and the values it reaches."""

    update: Update | None
    guard: ex.Expr
    location: str
    values: tuple[_Val, ...]
    in_range: bool


def compose(
    components: Sequence[Component],
    inputs: Mapping[str, Input],
    parameters: Mapping[str, Parameter],
    feeds: Mapping[str, tuple[str, str]],
) -> Composed:
    """The product of ``components`` (already in stepping order); ``feeds`` maps an input to
    the (component, output) that drives it, which removes it from the product's inputs."""
    return _Composer(components, inputs, parameters, feeds).run()


def component_moves(transition: Transition) -> tuple[str, ...]:
    """The components' transitions (``train.enter``) that one product transition takes."""
    return tuple(transition.name.split(" "))


def over_product(expr: ex.Expr, spec: Spec) -> ex.Expr:
    """A property's expression over the states of ``spec`` (itself, but for a spec with
    top-level ``variables:``, whose ``state`` is written as a location)."""
    if spec.components and not spec.components[0].qualified:
        return over_places(expr, spec.places)
    return expr


def over_places(expr: ex.Expr, places: Mapping[str, tuple[str, ...]]) -> ex.Expr:
    """A property of a spec with top-level ``variables:`` over its product's states:
    ``state == idle`` (a location, as written) becomes ``state in [idle[n=0], ...]``."""
    def where(loc: ex.Expr, negate: bool) -> ex.Expr | None:
        if not isinstance(loc, ex.Name):
            return None
        names = tuple(ex.Name(n) for n in places_where(places, 0, loc.id))
        inside: ex.Expr = ex.In(ex.Name("state"), names) if names else ex.Literal_(False)
        return ex.Not(inside) if negate else inside

    def is_state(n: ex.Expr) -> bool:
        return n == ex.Name("state") or n == ex.Call("prev", (ex.Name("state"),))

    def fn(n: ex.Expr) -> ex.Expr | None:
        if isinstance(n, ex.Compare) and len(n.ops) == 1 and n.ops[0] in ("==", "!="):
            a, b = n.operands
            item, loc = (a, b) if is_state(_bare(a)) else (b, a)
            if is_state(_bare(item)):
                got = where(loc, n.ops[0] == "!=")
                return None if got is None else _with_item(got, _bare(item))
        if isinstance(n, ex.In) and is_state(_bare(n.item)):
            parts = [where(o, False) for o in n.options]
            if all(p is not None for p in parts):
                names = tuple(x for p in parts if isinstance(p, ex.In) for x in p.options)
                return _with_item(ex.In(ex.Name("state"), names), _bare(n.item))
        return None

    return ex.replace(expr, fn) if places else expr


def _bare(n: ex.Expr) -> ex.Expr:
    """``n`` without its source offsets (``state`` and ``prev(state)`` compare equal so)."""
    if isinstance(n, ex.Name):
        return ex.Name(n.id)
    if isinstance(n, ex.Call) and len(n.args) == 1:
        return ex.Call(n.func, (_bare(n.args[0]),))
    return n


def _with_item(e: ex.Expr, item: ex.Expr) -> ex.Expr:
    """``e`` (over ``state``) over ``item`` (``state`` or ``prev(state)``)."""
    return ex.replace(e, lambda n: item if n == ex.Name("state") else None)


def places_where(places: Mapping[str, tuple[str, ...]], index: int, location: str) -> list[str]:
    """The product's states in which component ``index`` is at ``location``."""
    return [name for name, locs in places.items() if locs[index] == location]


class _Composer:
    def __init__(
        self,
        components: Sequence[Component],
        inputs: Mapping[str, Input],
        parameters: Mapping[str, Parameter],
        feeds: Mapping[str, tuple[str, str]],
    ) -> None:
        self.comps = tuple(components)
        self.params = {p.name: p.value for p in parameters.values()}
        self.feeds = dict(feeds)
        self.index = {c.name: i for i, c in enumerate(self.comps)}
        self.inputs = {k: v for k, v in inputs.items() if k not in feeds}
        for c in self.comps:
            if c.choice:
                names = tuple(u.transition.name for u in c.updates)
                self.inputs[c.qualify("choice")] = Input(
                    c.qualify("choice"), EnumDomain(names), names[0] if names else None,
                    f"which enabled transition of {c.name} fires (its nondeterministic choice)",
                )
        self.timer_names = {c.qualify(t) for c in self.comps for t in c.timers}
        self.free = set(self.inputs) | self.timer_names | set(self.params)
        self.names: dict[_Place, str] = {}
        self.order: list[_Place] = []

    # ------------------------------------------------------------------ the product

    def run(self) -> Composed:
        initial = self._start(lambda c: c.initial_state)
        invalid = self._start(lambda c: c.on_invalid or c.initial_state)
        rows: list[tuple[_Place, list[tuple[tuple[_Option, ...], ex.Expr, _Place]]]] = []
        queue = [initial, invalid]
        for p in queue:
            self._name(p)
        i = 0
        while i < len(queue):
            place = queue[i]
            i += 1
            moves = [] if not place.in_range else self._moves(place)
            for _, _, target in moves:
                if target not in self.names:
                    self._name(target)
                    queue.append(target)
                    if len(queue) > MAX_PLACES:
                        raise CompositionError(
                            f"the product of the components has more than {MAX_PLACES:,} "
                            "reachable states; narrow the variables' ranges or split the spec"
                        )
            rows.append((place, moves))
        states = {self.names[p]: self._state(p, initial, rows) for p in self.order}
        return Composed(
            inputs=MappingProxyType(self.inputs),
            timers=MappingProxyType(self._timers()),
            outputs=MappingProxyType(self._outputs()),
            states=MappingProxyType(states),
            on_invalid=self.names[invalid],
            transitions=tuple(self._transitions(rows)),
            places=MappingProxyType({self.names[p]: p.locations for p in self.order}),
        )

    def _start(self, location: Callable[[Component], str]) -> _Place:
        values = tuple(
            tuple(_as_val(v.initial) for v in c.variables.values()) for c in self.comps
        )
        return _Place(tuple(location(c) for c in self.comps), values)

    def _name(self, p: _Place) -> None:
        parts = []
        for c, loc, vals in zip(self.comps, p.locations, p.values, strict=True):
            if vals:
                shown = ",".join(f"{n}={_show(v)}" for n, v in zip(c.variables, vals, strict=True))
                loc = f"{loc}[{shown}]"
            parts.append(loc)
        name = "|".join(parts) + ("" if p.in_range else " (out of range)")
        self.names[p] = name
        self.order.append(p)

    def _moves(self, place: _Place) -> list[tuple[tuple[_Option, ...], ex.Expr, _Place]]:
        out = []
        for combo in self._combinations(place, 0, ()):
            guard = _conjunction([o.guard for o in combo])
            if guard == ex.Literal_(False):
                continue
            target = _Place(
                tuple(o.location for o in combo),
                tuple(o.values for o in combo),
                all(o.in_range for o in combo),
            )
            out.append((combo, guard, target))
        return out

    def _combinations(
        self, place: _Place, i: int, chosen: tuple[_Option, ...]
    ) -> Iterator[tuple[_Option, ...]]:
        if i == len(self.comps):
            yield chosen
            return
        for option in self._options(place, i, chosen):
            yield from self._combinations(place, i + 1, (*chosen, option))

    def _options(self, place: _Place, i: int, chosen: tuple[_Option, ...]) -> list[_Option]:
        c = self.comps[i]
        loc, vals = place.locations[i], place.values[i]
        env = _Env(self, c, place, chosen)
        out: list[_Option] = []
        leaving = [u for u in c.updates if loc in u.transition.sources]
        tries: list[tuple[Update, ex.Expr]] = []
        plain = [(u, env.fold(u.transition.when)) for u in leaving]
        if c.choice:  # the chosen one if enabled; else the first enabled, as without choice
            tries += [(u, _conjunction([g, _chosen(c, u)])) for u, g in plain]
        tries += plain
        for u, guard in tries:
            if guard == ex.Literal_(False):
                continue
            new_vals, ok = self._updated(c, u, env, vals)
            out.append(_Option(u, guard, u.transition.target, new_vals, ok))
            if guard == ex.Literal_(True):
                return out  # nothing after an always-enabled option can fire
        out.append(_Option(None, ex.Literal_(True), loc, vals, True))
        return out

    def _updated(
        self, c: Component, u: Update, env: _Env, vals: tuple[_Val, ...]
    ) -> tuple[tuple[_Val, ...], bool]:
        new = dict(zip(c.variables, vals, strict=True))
        ok = True
        for var, expr, text in u.sets:
            got = env.value(expr)
            if got is None:
                raise CompositionError(
                    f"component {c.name}, transition {u.transition.name}: 'set: {{{var}: "
                    f"{text}}}' must be computable from variables, states and parameters "
                    "(it reads an input or a timer; write one transition per case)"
                )
            domain = c.variables[var].domain
            if isinstance(domain, RealDomain):
                if not isinstance(got, Fraction) or got.denominator != 1:
                    raise CompositionError(
                        f"component {c.name}, transition {u.transition.name}: {var} is an "
                        f"integer, but '{text}' gives {_show(got)}"
                    )
                lo, hi = Fraction(domain.min), Fraction(domain.max)
                if not lo <= got <= hi:
                    ok = False
                    got = min(max(got, lo), hi)
            new[var] = got
        return tuple(new.values()), ok

    # ------------------------------------------------------------------ the parts

    def _state(self, p: _Place, initial: _Place, rows: Sequence[object]) -> State:
        outputs: dict[str, OutputValue] = {}
        for i, c in enumerate(self.comps):
            local = c.states[p.locations[i]]
            env = _Env(self, c, p, None)
            for name, value in local.outputs.items():
                outputs[c.qualify(name)] = (
                    env.fold(value) if isinstance(value, ex.Expr) else value
                )
            if c.qualified:
                outputs[f"{c.name}.state"] = p.locations[i]
            for (var, v), val in zip(c.variables.items(), p.values[i], strict=True):
                outputs[c.qualify(var)] = _as_value(val, v.domain)
        for fed, (comp, out) in self.feeds.items():
            outputs[fed] = outputs[self.comps[self.index[comp]].qualify(out)]
        if self._has_variables():
            outputs[IN_RANGE] = p.in_range
        finals = [
            c.states[loc].final
            for c, loc in zip(self.comps, p.locations, strict=True)
            if any(s.final for s in c.states.values())
        ]
        return State(
            self.names[p], MappingProxyType(outputs), initial=p == initial,
            final=bool(finals) and all(finals) and p.in_range,
        )

    def _has_variables(self) -> bool:
        return any(c.variables for c in self.comps)

    def _outputs(self) -> dict[str, Output]:
        out: dict[str, Output] = {}
        for c in self.comps:
            for name, o in c.outputs.items():
                out[c.qualify(name)] = Output(c.qualify(name), o.domain, o.description)
            if c.qualified:
                out[f"{c.name}.state"] = Output(
                    f"{c.name}.state", EnumDomain(tuple(c.states)), f"where {c.name} is"
                )
            for name, v in c.variables.items():
                out[c.qualify(name)] = Output(c.qualify(name), v.domain, v.description)
        for fed, (comp, name) in self.feeds.items():
            source = out[self.comps[self.index[comp]].qualify(name)]
            out[fed] = Output(fed, source.domain, f"{comp}'s {name}")
        if self._has_variables():
            out[IN_RANGE] = Output(
                IN_RANGE, BoolDomain(), "false once an update left a variable's range"
            )
        return out

    def _timers(self) -> dict[str, Timer]:
        out: dict[str, Timer] = {}
        for i, c in enumerate(self.comps):
            for name, t in c.timers.items():
                flat = self._by_place(i, t.while_)
                out[c.qualify(name)] = Timer(c.qualify(name), flat, ex.unparse(flat),
                                             t.description)
        return out

    def _by_place(self, i: int, expr: ex.Expr) -> ex.Expr:
        """``expr`` of component ``i`` over the product's ``state``: the places grouped by
        what is left of ``expr`` in them."""
        groups: dict[ex.Expr, list[str]] = {}
        for p in self.order:
            rest = _Env(self, self.comps[i], p, None).fold(expr)
            if rest != ex.Literal_(False):
                groups.setdefault(rest, []).append(self.names[p])
        if len(groups) == 1 and len(next(iter(groups.values()))) == len(self.order):
            return next(iter(groups))
        parts = []
        for rest, names in groups.items():
            where = ex.In(ex.Name("state"), tuple(ex.Name(n) for n in names))
            parts.append(where if rest == ex.Literal_(True) else _conjunction([where, rest]))
        return _disjunction(parts)

    def _transitions(
        self, rows: Sequence[tuple[_Place, list[tuple[tuple[_Option, ...], ex.Expr, _Place]]]]
    ) -> Iterator[Transition]:
        index = 0
        for place, moves in rows:
            for combo, guard, target in moves:
                if all(o.update is None for o in combo):
                    continue  # staying put is what the product does when nothing fires
                resets: list[str] = []
                names: list[str] = []
                for c, o in zip(self.comps, combo, strict=True):
                    if o.update is not None:
                        names.append(c.qualify(o.update.transition.name))
                        resets += [c.qualify(r) for r in o.update.transition.reset]
                yield Transition(
                    index, " ".join(names), (self.names[place],), self.names[target], guard,
                    ex.unparse(guard), tuple(dict.fromkeys(resets)),
                )
                index += 1


def _chosen(c: Component, u: Update) -> ex.Expr:
    return ex.Compare((ex.Name(c.qualify("choice")), ex.Name(u.transition.name)), ("==",))


class _Env:
    """The values one component's expression reads in one place, given the options of the
    components that stepped before it this tick (None: the place's own values)."""

    def __init__(
        self, composer: _Composer, comp: Component, place: _Place,
        chosen: tuple[_Option, ...] | None,
    ) -> None:
        self.k = composer
        self.comp = comp
        self.place = place
        self.chosen = chosen

    def _current(self, name: str) -> ex.Expr | None:
        """A same-tick name as the product sees it: a value node, a product name, or None."""
        k, c, p = self.k, self.comp, self.place
        i = k.index[c.name]
        if name == "state":
            return ex.Name(p.locations[i])
        if name in c.variables:
            return _node(p.values[i][list(c.variables).index(name)])
        if name in c.timers:
            return ex.Name(c.qualify(name))
        if name in k.feeds:
            comp, out = k.feeds[name]
            return self._other(comp, out)
        head, _, tail = name.partition(".")
        if tail and head in k.index:
            return self._other(head, tail)
        return None

    def _other(self, comp: str, name: str) -> ex.Expr:
        k = self.k
        j = k.index[comp]
        other = k.comps[j]
        if name in other.timers:
            return ex.Name(other.qualify(name))
        if self.chosen is None:  # a place's own values (timers' conditions and outputs)
            loc, vals = self.place.locations[j], self.place.values[j]
        elif j < len(self.chosen):
            loc, vals = self.chosen[j].location, self.chosen[j].values
        else:  # the loader orders components so that this does not happen
            raise CompositionError(f"{self.comp.name} reads {comp}.{name} before {comp} steps")
        return self._value_of(other, loc, vals, name)

    def _value_of(self, c: Component, loc: str, vals: tuple[_Val, ...], name: str) -> ex.Expr:
        if name == "state":
            return ex.Name(loc)
        if name in c.variables:
            return _node(vals[list(c.variables).index(name)])
        value = c.states[loc].outputs[name]
        if isinstance(value, Hold):
            raise CompositionError(
                f"{self.comp.name} reads {c.name}.{name}, which {c.name} holds in {loc}; "
                "read a variable instead"
            )
        if isinstance(value, ex.Expr):
            return _own_names(c, loc, vals, value)
        return _node(_as_val(value))

    def _previous(self, name: str) -> ex.Expr:
        k, p = self.k, self.place
        head, _, tail = name.partition(".")
        if tail and head in k.index:
            j = k.index[head]
            return self._value_of(k.comps[j], p.locations[j], p.values[j], tail)
        i = k.index[self.comp.name]
        return self._value_of(self.comp, p.locations[i], p.values[i], name)

    def substitute(self, expr: ex.Expr) -> ex.Expr:
        def fn(n: ex.Expr) -> ex.Expr | None:
            if isinstance(n, ex.Call) and n.func == "prev" and isinstance(n.args[0], ex.Name):
                return self._previous(n.args[0].id)
            if isinstance(n, ex.Name):
                return self._current(n.id)
            return None

        return ex.replace(expr, fn)

    def fold(self, expr: ex.Expr) -> ex.Expr:
        return _fold(self.substitute(expr), self.k.free, self.k.params)

    def value(self, expr: ex.Expr) -> _Val | None:
        return _value(self.substitute(expr), self.k.free, self.k.params)


def _own_names(c: Component, loc: str, vals: tuple[_Val, ...], expr: ex.Expr) -> ex.Expr:
    """One of ``c``'s output expressions as another component reads it: ``c``'s location and
    variables by value, its timers by their spec-wide names."""
    def fn(n: ex.Expr) -> ex.Expr | None:
        if not isinstance(n, ex.Name):
            return None
        if n.id == "state":
            return ex.Name(loc)
        if n.id in c.variables:
            return _node(vals[list(c.variables).index(n.id)])
        return ex.Name(c.qualify(n.id)) if n.id in c.timers else None

    return ex.replace(expr, fn)


# ---------------------------------------------------------------------- folding


def _node(v: _Val) -> ex.Expr:
    if isinstance(v, bool):
        return ex.Literal_(v)
    if isinstance(v, Fraction):
        return ex.Num(v) if v >= 0 else ex.Neg(ex.Num(-v))
    return ex.Name(v)


def _as_val(v: Value) -> _Val:
    if isinstance(v, bool | str):
        return v
    return Fraction(v).limit_denominator(10**12) if isinstance(v, float) else Fraction(v)


def _as_value(v: _Val, domain: object) -> Value:
    return float(v) if isinstance(v, Fraction) else v


def _show(v: _Val) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, Fraction):
        return str(v.numerator) if v.denominator == 1 else str(float(v))
    return v


def _value(node: ex.Expr, free: set[str], params: Mapping[str, Fraction]) -> _Val | None:
    """The value of ``node`` if it reads nothing in ``free`` (inputs, timers), else None."""
    match node:
        case ex.Num(value=v):
            return v
        case ex.Literal_(value=b):
            return b
        case ex.Name(id=ident):
            if ident in params:
                return params[ident]
            return None if ident in free else ident
        case ex.Neg(operand=a):
            va = _value(a, free, params)
            return -va if isinstance(va, Fraction) else None
        case ex.BinOp(op=op, left=a, right=b):
            va, vb = _value(a, free, params), _value(b, free, params)
            if not isinstance(va, Fraction) or not isinstance(vb, Fraction):
                return None
            if op == "/":
                return None if vb == 0 else va / vb
            return {"+": va + vb, "-": va - vb, "*": va * vb}[op]
        case ex.Not(operand=a):
            va = _value(a, free, params)
            return None if va is None else not va
        case ex.BoolOp(op=op, operands=ops):
            vals = [_value(a, free, params) for a in ops]
            if any(v is None for v in vals):
                return None
            return all(vals) if op == "and" else any(vals)
        case ex.Implies(left=a, right=b):
            va, vb = _value(a, free, params), _value(b, free, params)
            return None if va is None or vb is None else (not va) or bool(vb)
        case ex.Compare(operands=ops, ops=cmps):
            vals = [_value(a, free, params) for a in ops]
            known = [v for v in vals if v is not None]
            if len(known) < len(vals):
                return None
            return all(_compare(known[i], c, known[i + 1]) for i, c in enumerate(cmps))
        case ex.In(item=item, options=options):
            vi = _value(item, free, params)
            vo = [_value(o, free, params) for o in options]
            return None if vi is None or any(v is None for v in vo) else vi in vo
    return None


def _compare(a: _Val, op: str, b: _Val) -> bool:
    if op == "==":
        return a == b
    if op == "!=":
        return a != b
    assert isinstance(a, Fraction) and isinstance(b, Fraction)
    return {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[op]


def _fold(node: ex.Expr, free: set[str], params: Mapping[str, Fraction]) -> ex.Expr:
    """``node`` with every boolean sub-expression that reads nothing free folded to a
    literal, and the connectives simplified around them."""
    v = _value(node, free, params)
    if isinstance(v, bool):
        return ex.Literal_(v)
    match node:
        case ex.Not(operand=a):
            inner = _fold(a, free, params)
            return ex.Not(inner, node.offset)
        case ex.BoolOp(op=op, operands=ops):
            parts = [_fold(a, free, params) for a in ops]
            return (_conjunction if op == "and" else _disjunction)(parts)
        case ex.Implies(left=a, right=b):
            fa, fb = _fold(a, free, params), _fold(b, free, params)
            if fa == ex.Literal_(False) or fb == ex.Literal_(True):
                return ex.Literal_(True)
            if fa == ex.Literal_(True):
                return fb
            return ex.Implies(fa, fb, node.offset)
    return node


def _conjunction(parts: Sequence[ex.Expr]) -> ex.Expr:
    return _joined("and", parts)


def _disjunction(parts: Sequence[ex.Expr]) -> ex.Expr:
    return _joined("or", parts)


def _joined(op: str, parts: Sequence[ex.Expr]) -> ex.Expr:
    """``parts`` joined by ``op`` (and, or), flattened, with the constants folded."""
    unit = op == "and"  # the constant that leaves the other side as it is
    kept: list[ex.Expr] = []
    for p in parts:
        if p == ex.Literal_(not unit):
            return ex.Literal_(not unit)
        if p == ex.Literal_(unit):
            continue
        kept += list(p.operands) if isinstance(p, ex.BoolOp) and p.op == op else [p]
    if not kept:
        return ex.Literal_(unit)
    return kept[0] if len(kept) == 1 else ex.BoolOp(op, tuple(kept))  # type: ignore[arg-type]

