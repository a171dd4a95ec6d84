"""The finite model that the Promela export writes: the supervisor over region indices, the
outputs it must remember, and each atom as a decision tree over the slots it reads."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

from automaton import Spec, Supervisor, UnsupportedSpecError, compile
from automaton import expr as ex
from automaton.analysis import InputPartition, comparisons, partition
from automaton.model import BoolDomain, EnumDomain, Hold, RealDomain, Value
from verify.logic.ltl import expressions
from verify.logic.propcode import PropertyCodegen, output_expr
from verify.logic.properties import Assumption, Property, assumptions_of, parse_assumptions
from verify.spin.syntax import (
    FALSE,
    TRUE,
    Slot,
    conj,
    disj,
    ident,
    mangle,
    negate,
    spin_formula,
    tree,
)

__all__ = ["EXPORTED_KINDS", "PromelaModel", "block_names", "exported", "output_node"]

_MAX_TABLE = 1 << 16


EXPORTED_KINDS = ("invariant", "reachable", "response", "precedence", "leads_to", "ltl")
"""The property kinds the export writes; ``leads_to`` and ``ltl`` only when SPIN's LTL can say
them (see :func:`spin_formula`)."""


def _temporal_ok(p: Property, assumptions: Sequence[Assumption], with_assumptions: bool) -> bool:
    """Whether the export states ``p``: checked under no assumption, or, ``with_assumptions``,
    under assumptions SPIN can say (by default none: SPIN's own LTL translation of fairness
    assumptions such as ``F G p`` and ``G (p -> F q)`` in a claim ran for minutes on the
    bundled spec without finishing); for ``leads_to`` and ``ltl``, a formula SPIN can say;
    not judged from the initial configuration, which the export does not state as a tick."""
    given = assumptions_of(p, assumptions)
    if p.include_initial or (given and not with_assumptions):
        return False
    if any(spin_formula(a.formula, lambda _a: "a") is None for a in given):
        return False
    if p.kind not in ("leads_to", "ltl"):
        return True
    return spin_formula(p.formula, lambda _a: "a") is not None


def exported(
    properties: Iterable[Property],
    assumptions: Sequence[Assumption],
    with_assumptions: bool = False,
) -> tuple[Property, ...]:
    """The properties the export writes, in order: every kind in :data:`EXPORTED_KINDS`
    checked under no assumption (``leads_to``/``ltl``: in a spec without assumptions, or
    naming none), or ``with_assumptions`` also those under assumptions without past
    operators or X; ``leads_to``/``ltl`` only without past operators or X."""
    return tuple(
        p for p in properties
        if p.kind in EXPORTED_KINDS and _temporal_ok(p, assumptions, with_assumptions)
    )


def block_names(
    properties: Sequence[Property],
    assumptions: Sequence[Assumption],
    with_assumptions: bool = False,
) -> dict[str, tuple[str, ...]]:
    """The ``ltl`` blocks of each exported property: its own, then (response, precedence,
    leads_to) its trigger's, then (under assumptions) the assumptions' alone."""
    out: dict[str, tuple[str, ...]] = {}
    seen: set[str] = set()
    for p in exported(properties, assumptions, with_assumptions):
        base = mangle(p.name)
        triggered = p.kind in ("response", "precedence", "leads_to")
        names: tuple[str, ...] = (base, f"{base}__trigger") if triggered else (base,)
        if assumptions_of(p, assumptions):
            names += (f"{base}__assumed",)
        for n in names:
            if n in seen:
                raise UnsupportedSpecError(
                    f"property {p.name}: its Promela name {n} is already taken by another "
                    "property (names differing only in '-' and '_' clash)"
                )
            seen.add(n)
        out[p.name] = names
    return out


def _float_key(v: Value) -> Any:
    return (type(v).__name__, v)


def output_node(value: Any) -> ex.Expr:
    """A constant output value as an expression."""
    node = output_expr(value)
    assert node is not None, "a held output has no expression"
    return node


def _right_first(node: ex.Expr) -> Iterator[ex.Expr]:
    """Every node, parents first and the last child first: the order in which the model
    meets slots and remembered outputs, and so the order of its decision trees."""
    stack = [node]
    while stack:
        n = stack.pop()
        yield n
        stack.extend(ex.children(n))


def _prev_arg(node: ex.Expr) -> str | None:
    if isinstance(node, ex.Call) and node.func == "prev" and isinstance(node.args[0], ex.Name):
        return node.args[0].id
    return None


class PromelaModel:
    def __init__(
        self,
        spec: Spec,
        properties: Sequence[Property],
        expose: bool,
        with_assumptions: bool = False,
    ) -> None:
        self.assumptions = parse_assumptions(spec)
        self.with_assumptions = with_assumptions
        chosen = exported(properties, self.assumptions, with_assumptions)
        self.skipped = tuple(p for p in properties if p not in chosen)
        properties = chosen
        self.spec = spec
        # Atoms of the exported LTL formulas and of the assumptions they are checked under,
        # each a bit the tick computes; by text, so that formulas share them.
        self.atoms: dict[str, ex.Expr] = {}
        for p in properties:
            formulas = [a.formula for a in assumptions_of(p, self.assumptions)]
            if p.kind in ("leads_to", "ltl"):
                formulas.append(p.formula)
            for e in (e for f in formulas for e in expressions(f)):
                self.atoms.setdefault(ex.unparse(e), e)
        self.expose = expose
        self.gate = True  # atoms reading inputs are false on invalid ticks (properties)
        self.properties = tuple(properties)
        self.sup: Supervisor = compile(spec)
        self.gen = PropertyCodegen(spec)
        self.state_names = spec.state_names
        self.out_names = tuple(spec.outputs)
        self.inputs_set = set(spec.inputs)
        self._check_outputs()
        self.memory = self._memory_outputs()
        self.mem_values = {k: self._memory_values(k) for k in self.memory}
        inputs, self.timers = partition(spec, self._partition_exprs())
        self.inputs = tuple(self._merge_enum(p) for p in inputs)
        self.input_part = {p.name: p for p in self.inputs}
        self.timer_part = {t.name: t for t in self.timers}
        self.base_inputs = {p.name: p.representatives[0] for p in self.inputs}
        self.initial_outputs = self.sup.initial().outputs
        self._fn_cache: dict[str, Callable[..., bool]] = {}

    # ---- what the model remembers

    def _check_outputs(self) -> None:
        for state in self.spec.states.values():
            for name, value in state.outputs.items():
                if isinstance(value, Hold | str | float | bool):
                    continue
                if ex.names(value) & set(self.spec.timers):
                    raise UnsupportedSpecError(
                        f"output {name} of state {state.name} reads a timer; the Promela "
                        "export needs outputs that depend on the state and the tick's inputs"
                    )

    def _memory_outputs(self) -> list[int]:
        held = {
            k
            for k, name in enumerate(self.out_names)
            if any(isinstance(st.outputs[name], Hold) for st in self.spec.states.values())
        }
        for e in self._property_exprs():
            for n in _right_first(e):
                arg = _prev_arg(n)
                if arg in self.spec.outputs:
                    held.add(self.out_names.index(arg))
        return sorted(held)

    def _property_exprs(self) -> list[ex.Expr]:
        """Every expression a property or an exported atom evaluates on ticks."""
        return [e for p in self.properties for e in p.parts.values()] + list(self.atoms.values())

    def _memory_values(self, k: int) -> tuple[Value, ...]:
        name = self.out_names[k]
        domain = self.spec.outputs[name].domain
        if isinstance(domain, EnumDomain):
            return domain.values
        if isinstance(domain, BoolDomain):
            return (False, True)
        values: list[float] = []
        for st in self.spec.states.values():
            v = st.outputs[name]
            if isinstance(v, Hold):
                continue
            if not isinstance(v, float):
                raise UnsupportedSpecError(
                    f"output {name} is a real computed from inputs and is held (or read with "
                    "prev); the Promela export cannot remember it exactly"
                )
            if v not in values:
                values.append(v)
        return tuple(sorted(values))

    def mem_index(self, k: int, value: Value) -> int:
        values = self.mem_values[k]
        for j, v in enumerate(values):
            if type(v) is type(value) and v == value:
                return j
        raise AssertionError((k, value))  # pragma: no cover

    # ---- the partition

    def _partition_exprs(self) -> list[ex.Expr]:
        spec = self.spec
        exprs: list[ex.Expr] = [t.when for t in spec.transitions]
        exprs += [t.while_ for t in spec.timers.values()]
        mem_names = {self.out_names[k]: k for k in self.memory}
        for st in spec.states.values():
            for name, value in st.outputs.items():
                if name in mem_names and not isinstance(value, Hold | str | float | bool):
                    exprs.append(value)  # a bool output computed from inputs, remembered
        for part in self._property_exprs():
            for st in spec.states.values():
                sub = self._substitute_state(part, st.name)
                for a, op, b in comparisons(sub):
                    atom = ex.Compare((a, b), (op,))
                    if not (ex.names(atom) & (self.real_inputs | set(spec.timers))):
                        continue
                    exprs.extend(self._expand_memory(atom))
        return exprs

    def _all_exprs(self) -> list[ex.Expr]:
        spec = self.spec
        out: list[ex.Expr] = [t.when for t in spec.transitions]
        out += [t.while_ for t in spec.timers.values()]
        out += self._property_exprs()
        for st in spec.states.values():
            out += [v for v in st.outputs.values() if not isinstance(v, Hold | str | float | bool)]
        return out

    def _merge_enum(self, part: InputPartition) -> InputPartition:
        """Values of an enum input that no expression tells apart become one class.

        Exact when every use of the input is ``input == V``, ``input != V`` or ``input in
        [V, ...]``: values with the same memberships in those sets behave the same everywhere.
        """
        name = part.name
        if not isinstance(self.spec.inputs[name].domain, EnumDomain):
            return part
        sets: list[frozenset[str]] = []
        uses = allowed = 0
        for e in self._all_exprs():
            for n in _right_first(e):
                if isinstance(n, ex.Name) and n.id == name:
                    uses += 1
                other: list[ex.Expr] = []
                if isinstance(n, ex.Compare) and len(n.ops) == 1 and n.ops[0] in ("==", "!="):
                    a, b = n.operands
                    if isinstance(a, ex.Name) and a.id == name:
                        other = [b]
                    elif isinstance(b, ex.Name) and b.id == name:
                        other = [a]
                elif isinstance(n, ex.In) and isinstance(n.item, ex.Name) and n.item.id == name:
                    other = list(n.options)
                if other and all(
                    isinstance(o, ex.Name) and o.id in part.representatives for o in other
                ):
                    allowed += 1
                    sets.append(frozenset(o.id for o in other if isinstance(o, ex.Name)))
        if uses != allowed:
            return part
        classes: dict[tuple[bool, ...], str] = {}
        for v in part.representatives:
            classes.setdefault(tuple(v in s for s in sets), v)
        return InputPartition(name, tuple(classes.values()))

    @property
    def real_inputs(self) -> set[str]:
        return {n for n, i in self.spec.inputs.items() if isinstance(i.domain, RealDomain)}

    def _substitute_state(self, node: ex.Expr, state: str) -> ex.Expr:
        """Outputs not remembered -> their value in ``state``; prev(state/timer) -> bare."""
        values = self.spec.states[state].outputs
        mem_names = {self.out_names[k] for k in self.memory}

        def fn(n: ex.Expr) -> ex.Expr | None:
            if isinstance(n, ex.Name) and n.id in self.spec.outputs and n.id not in mem_names:
                return output_node(values[n.id])
            arg = _prev_arg(n)
            if arg is not None and (arg == "state" or arg in self.spec.timers):
                return ex.Name(arg)
            return None

        return ex.replace(node, fn)

    def _expand_memory(self, atom: ex.Expr) -> list[ex.Expr]:
        """``atom`` with each remembered output (or prev of it) replaced by each of its values."""
        refs: list[ex.Expr] = []
        for n in _right_first(atom):
            arg = _prev_arg(n)
            is_output = isinstance(n, ex.Name) and n.id in self.spec.outputs
            if (arg is not None or is_output) and n not in refs:
                refs.append(n)
        if not refs:
            return [atom]
        choices = []
        for r in refs:
            name = _prev_arg(r) or (r.id if isinstance(r, ex.Name) else "")
            choices.append(self.mem_values[self.out_names.index(name)])
        out = []
        for combo in itertools.product(*choices):
            table = dict(zip(map(ex.unparse, refs), combo, strict=True))

            def fn(n: ex.Expr, table: dict[str, Value] = table) -> ex.Expr | None:
                key = ex.unparse(n) if isinstance(n, ex.Name | ex.Call) else None
                if key is not None and key in table:
                    return output_node(table[key])
                return None

            out.append(ex.replace(atom, fn))
        return out

    # ---- slots

    def _input_slot(self, name: str) -> Slot:
        part = self.input_part[name]
        return Slot("input", name, f"r_{ident(name)}", part.representatives)

    def _timer_slot(self, name: str, prev: bool) -> Slot:
        t = self.timer_part[name]
        reps = tuple(t.representative(r) for r in range(t.size))
        var = f"pc_{ident(name)}" if prev else f"c_{ident(name)}"
        return Slot("ptimer" if prev else "timer", name, var, reps, t.cuts)

    def _state_slot(self, prev: bool) -> Slot:
        n = len(self.state_names)
        return Slot(
            "pstate" if prev else "state", "state", "ps" if prev else "st", tuple(range(n))
        )

    def _mem_slot(self, name: str, prev: bool) -> Slot:
        k = self.out_names.index(name)
        var = f"po_{ident(name)}" if prev else f"o_{ident(name)}"
        return Slot("pmem" if prev else "mem", name, var, self.mem_values[k])

    def slots(self, node: ex.Expr) -> list[Slot]:
        found: dict[str, Slot] = {}

        def add(s: Slot) -> None:
            found.setdefault(s.var, s)

        mem_names = {self.out_names[k] for k in self.memory}
        prev_nodes: set[int] = set()
        for n in _right_first(node):
            arg = _prev_arg(n)
            if arg is not None:
                assert isinstance(n, ex.Call)
                prev_nodes.add(id(n.args[0]))
                if arg == "state":
                    add(self._state_slot(True))
                elif arg in self.spec.timers:
                    add(self._timer_slot(arg, True))
                else:
                    add(self._mem_slot(arg, True))
                continue
            if not isinstance(n, ex.Name) or id(n) in prev_nodes:
                continue
            ident = n.id
            if ident in self.spec.inputs:
                add(self._input_slot(ident))
            elif ident in self.spec.timers:
                add(self._timer_slot(ident, False))
            elif ident == "state":
                add(self._state_slot(False))
            elif ident in mem_names:
                add(self._mem_slot(ident, False))
            elif ident in self.spec.outputs:
                add(self._state_slot(False))
                for st in self.spec.states.values():
                    v = st.outputs[ident]
                    if not isinstance(v, Hold | str | float | bool):
                        for used in sorted(ex.names(v) & self.inputs_set):
                            add(self._input_slot(used))
        order = ["state", "pstate", "input", "timer", "ptimer", "mem", "pmem"]
        return sorted(found.values(), key=lambda s: (order.index(s.kind), s.var))

    # ---- atoms

    def _function(self, node: ex.Expr) -> Callable[..., bool]:
        key = ex.unparse(node)
        fn = self._fn_cache.get(key)
        if fn is None:
            fn = self._fn_cache[key] = self.gen.property_function(node)
        return fn

    def atom(self, node: ex.Expr) -> str:
        """A boolean leaf (comparison, membership, bool variable) as a Promela boolean.

        One that reads an input is false on an invalid tick (the inputs are unknown there).
        """
        leaf = self.leaf(node)
        if self.gate and ex.names(node) & self.inputs_set:
            return conj(["!inv", leaf])
        return leaf

    def leaf(self, node: ex.Expr) -> str:
        fast = self._direct_equality(node)
        if fast is not None:
            return fast
        slots = self.slots(node)
        total = 1
        for s in slots:
            total *= s.size
        if total > _MAX_TABLE:
            raise UnsupportedSpecError(
                f"{ex.unparse(node)!r} reads {', '.join(s.var for s in slots)}: too many "
                "combinations to translate to Promela"
            )
        fn = self._function(node)
        n_timers = len(self.spec.timers)
        timer_k = {name: k for k, name in enumerate(self.spec.timers)}
        table: list[bool] = []
        for combo in itertools.product(*(range(s.size) for s in slots)):
            inputs = dict(self.base_inputs)
            state = pstate = 0
            counts = [0] * n_timers
            pcounts = [0] * n_timers
            mem: dict[int, Value] = {}
            pmem: list[Value] = list(self.initial_outputs)
            for s, idx in zip(slots, combo, strict=True):
                value = s.values[idx]
                if s.kind == "input":
                    inputs[s.name] = value
                elif s.kind == "state":
                    state = value
                elif s.kind == "pstate":
                    pstate = value
                elif s.kind == "timer":
                    counts[timer_k[s.name]] = value
                elif s.kind == "ptimer":
                    pcounts[timer_k[s.name]] = value
                elif s.kind == "mem":
                    mem[self.out_names.index(s.name)] = value
                else:
                    pmem[self.out_names.index(s.name)] = value
            raw = self.sup.rule.outputs(state, inputs, [0] * n_timers, self.initial_outputs)
            outputs = tuple(mem.get(k, raw[k]) for k in range(len(raw)))
            table.append(
                bool(fn(inputs, state, outputs, counts, pstate, tuple(pmem), tuple(pcounts)))
            )
        return tree(slots, tuple(table))

    def _direct_equality(self, node: ex.Expr) -> str | None:
        """``a == b`` / ``a != b`` between two index variables of the same values."""
        if not (isinstance(node, ex.Compare) and len(node.ops) == 1 and node.ops[0] in "==!="):
            return None
        sides = []
        for operand in node.operands:
            arg = _prev_arg(operand)
            ident = operand.id if isinstance(operand, ex.Name) else None
            if arg == "state" or ident == "state":
                sides.append(self._state_slot(arg is not None))
            elif arg is not None and arg in self.spec.outputs:
                sides.append(self._mem_slot(arg, True))
            elif ident is not None and ident in {self.out_names[k] for k in self.memory}:
                sides.append(self._mem_slot(ident, False))
            else:
                return None
        a, b = sides
        if a.values != b.values or a.var == b.var:
            return None
        return f"({a.var} {node.ops[0]} {b.var})"

    def rule(self, node: ex.Expr) -> str:
        """A guard or ``while`` (evaluated on valid ticks only, so without the invalid gate)."""
        self.gate = False
        try:
            return self.formula(node)
        finally:
            self.gate = True

    def formula(self, node: ex.Expr) -> str:
        """A type-checked boolean expression as a Promela boolean over the model's variables."""
        match node:
            case ex.Literal_(value=v):
                return TRUE if v else FALSE
            case ex.Not(operand=a):
                return negate(self.formula(a))
            case ex.BoolOp(op=op, operands=ops):
                parts = [self.formula(a) for a in ops]
                return conj(parts) if op == "and" else disj(parts)
            case ex.Implies(left=a, right=b):
                return disj([negate(self.formula(a)), self.formula(b)])
        return self.atom(node)

    def part(self, node: ex.Expr) -> str:
        """A property part (its comparisons that read inputs are false on an invalid tick)."""
        return self.formula(node)

    # ---- the model text
