"""Promela export of a supervisor, and the SPIN run that cross-checks ``taskvet check``.

The export is a model with the supervisor's tick semantics, written so that SPIN needs only
small integers and bits. Real inputs become *region indices*: :func:`automaton.analysis.partition`
splits every input domain and every timer's counts so that each comparison in a guard, a
``while``, an output read by a property or a property is constant on a region. Each such
comparison (an *atom*) is evaluated in Python with the spec's own number semantics, once per
combination of the regions it reads, and written as a Promela boolean over the indices. Promela
therefore compares no reals and does no arithmetic but saturated counting.

One iteration of the model's loop is one tick, inside ``atomic`` (so a depth-first search
stores only the states between ticks):

1. one nondeterministic choice per input among its regions (the last choice also offers an
   *invalid sample*); enum values that no expression tells apart share one region;
2. one ``d_step``: the prev values are saved; an invalid sample enters ``on_invalid`` and resets
   every timer; otherwise every timer counts (saturated at its last cut) or drops to 0, the
   first transition whose source and guard hold is taken and its resets applied; the outputs
   that some state holds (or that a property reads through ``prev``) are updated; each
   property's bit or monitor is computed; ``ticked`` is set.

On an invalid tick every comparison of a property that reads an input is false (``!inv &&``),
and an invariant that reads an input is not required (taskvet's semantics). Every tick takes
the same number of SPIN steps, so SPIN's breadth-first search (``-DBFS``) finds the trails
shortest in ticks. Each property is one ``ltl`` block named after it (``-`` becomes ``_``):

* ``invariant: P``: ``[] ok_NAME``, the bit of ``P`` (or ``inv || P`` when P reads an input);
* ``reachable: P``: ``[] !at_NAME``; a SPIN *violation* is the witness, so taskvet's
  ``holds`` is SPIN's ``errors: 1``;
* ``response`` / ``precedence``: ``[] !bad_NAME`` over a monitor in the model, plus the block
  ``NAME__trigger`` (``[] !trig_NAME``, a sticky bit set when the ``if`` / the ``then`` holds)
  whose violation shows the property is not vacuous;
* ``leads_to`` and ``ltl``: ``!ticked U (ticked && F)`` with F the formula in SPIN's LTL over
  one bit per atom (computed on the tick; between ticks the bits stay, so a formula without X
  means the same), plus a trigger block for ``leads_to``; checked for acceptance cycles
  (``pan -a``). Formulas with past operators or X, and every temporal property of a spec with
  ``assumptions`` (SPIN's LTL translation of fairness in the claim does not finish on the
  bundled spec), are listed in a comment instead.

With ``expose=True`` invariants and reachability are written as formulas over the tick's
variables instead, ``[] ((ticked && !inv) -> P)`` and ``[] !(ticked && P)``; the inputs'
regions and prev values they read then stay in the state vector (more states, same verdicts).

A tutorial, from Python::

    >>> from automaton import load
    >>> text = to_promela(load("specs/pick_and_place.yaml"))
    >>> "ltl end_reachable" in text and "d_step" in text
    True

and from the shell (SPIN 6)::

    taskvet export promela specs/pick_and_place.yaml -o pp.pml
    spin -a pp.pml && gcc -O2 -DBFS -DSAFETY -o pan pan.c
    ./pan -N low_confidence_stops        # errors: 0  -> the invariant holds
    ./pan -N end_reachable               # errors: 1  -> End is reachable
    spin -t pp.pml | grep -c @tick       # the witness's length in ticks

:func:`spin_verdicts` does exactly that and maps SPIN's answers back to taskvet's statuses.
"""

from __future__ import annotations

import itertools
import re
import subprocess
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from automaton import Spec, Supervisor, UnsupportedSpecError, compile
from automaton import expr as ex
from automaton.analysis import InputPartition, comparisons, partition
from automaton.model import BoolDomain, EnumDomain, Hold, RealDomain, Value
from verify.logic.ltl import Atom, Formula, Unary, expressions
from verify.logic.propcode import PropertyCodegen, output_expr
from verify.logic.properties import Assumption, Property, parse_assumptions, parse_properties

__all__ = [
    "EXPORTED_KINDS",
    "SpinVerdict",
    "block_names",
    "compile_pan",
    "exported",
    "spin_verdicts",
    "to_promela",
]

TICK_MARK = "@tick"
"""What the model prints once per tick (``spin -t`` replays count them)."""

_MAX_TABLE = 1 << 16
_RESERVED = frozenset(
    [
        "active",
        "assert",
        "atomic",
        "bit",
        "bool",
        "break",
        "byte",
        "chan",
        "d_step",
        "D_proctype",
        "do",
        "else",
        "empty",
        "enabled",
        "eval",
        "false",
        "fi",
        "full",
        "goto",
        "hidden",
        "if",
        "init",
        "inline",
        "int",
        "len",
        "local",
        "ltl",
        "mtype",
        "nempty",
        "never",
        "nfull",
        "od",
        "of",
        "pc_value",
        "printf",
        "printm",
        "priority",
        "proctype",
        "provided",
        "run",
        "select",
        "short",
        "skip",
        "timeout",
        "true",
        "typedef",
        "unless",
        "unsigned",
        "xr",
        "xs",
        "np_",
        "st",
        "ps",
        "inv",
        "ticked",
        "taken",
        "n_inv",
        "supervisor",
    ]
)

TRUE, FALSE = "true", "false"


# ------------------------------------------------------------------------- formula helpers


def _and(parts: Iterable[str]) -> str:
    out: list[str] = []
    for p in parts:
        if p == FALSE:
            return FALSE
        if p != TRUE and p not in out:
            out.append(p)
    if not out:
        return TRUE
    return out[0] if len(out) == 1 else "(" + " && ".join(out) + ")"


def _or(parts: Iterable[str]) -> str:
    out: list[str] = []
    for p in parts:
        if p == TRUE:
            return TRUE
        if p != FALSE and p not in out:
            out.append(p)
    if not out:
        return FALSE
    return out[0] if len(out) == 1 else "(" + " || ".join(out) + ")"


def _not(p: str) -> str:
    if p == TRUE:
        return FALSE
    if p == FALSE:
        return TRUE
    return f"!({p})"


def _ranges(values: Iterable[int]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for v in sorted(set(values)):
        if out and out[-1][1] == v - 1:
            out[-1] = (out[-1][0], v)
        else:
            out.append((v, v))
    return out


def _index_in(var: str, values: Iterable[int], size: int) -> str:
    """``var`` (an index in 0..size-1) is one of ``values``."""
    chosen = set(values)
    if len(chosen) == size:
        return TRUE
    if not chosen:
        return FALSE
    rest = set(range(size)) - chosen
    if len(rest) == 1 and len(_ranges(chosen)) > 1:
        return f"{var} != {next(iter(rest))}"

    def one(a: int, b: int) -> str:
        if a == b:
            return f"{var} == {a}"
        if a == 0:
            return f"{var} <= {b}"
        if b == size - 1:
            return f"{var} >= {a}"
        return f"({var} >= {a} && {var} <= {b})"

    return _or(one(a, b) for a, b in _ranges(chosen))


# ------------------------------------------------------------------------- slots


SlotKind = Literal["input", "timer", "ptimer", "state", "pstate", "mem", "pmem"]


@dataclass(frozen=True, slots=True)
class _Slot:
    """A finite variable of the model that an atom reads: its Promela name and its values."""

    kind: SlotKind
    name: str  # the spec's name (input, timer, output; "state")
    var: str  # the Promela variable
    values: tuple[Any, ...]  # the Python value of each index (timers: representative counts)
    cuts: tuple[int, ...] = ()  # timers: region k is counts in [cuts[k-1], cuts[k])

    @property
    def size(self) -> int:
        return len(self.values)

    def condition(self, indices: Iterable[int]) -> str:
        if self.kind not in ("timer", "ptimer"):
            return _index_in(self.var, indices, self.size)
        chosen = set(indices)
        if len(chosen) == self.size:
            return TRUE
        terms = []
        for a, b in _ranges(chosen):
            lo = 0 if a == 0 else self.cuts[a - 1]
            parts = [f"{self.var} >= {lo}"] if lo > 0 else []
            if b < self.size - 1:
                parts.append(f"{self.var} < {self.cuts[b]}")
            terms.append(_and(parts))
        return _or(terms)


def _float_key(v: Value) -> Any:
    return (type(v).__name__, v)


def _output_node(value: Any) -> ex.Expr:
    node = output_expr(value)
    assert node is not None, "a held output has no expression"
    return node


def _walk(node: ex.Expr) -> Iterable[ex.Expr]:
    stack = [node]
    while stack:
        n = stack.pop()
        yield n
        match n:
            case ex.Not(operand=a) | ex.Neg(operand=a):
                stack.append(a)
            case ex.BoolOp(operands=ops) | ex.Compare(operands=ops):
                stack.extend(ops)
            case ex.In(item=item, options=options):
                stack.append(item)
                stack.extend(options)
            case ex.BinOp(left=a, right=b) | ex.Implies(left=a, right=b):
                stack.extend((a, b))
            case ex.Call(args=args):
                stack.extend(args)


def _prev_arg(node: ex.Expr) -> str | None:
    if isinstance(node, ex.Call) and node.func == "prev" and isinstance(node.args[0], ex.Name):
        return node.args[0].id
    return None


def mangle(name: str) -> str:
    """A property name as a Promela identifier (``-`` becomes ``_``)."""
    out = name.replace("-", "_")
    while out in _RESERVED:
        out += "_"
    return out


EXPORTED_KINDS = ("invariant", "reachable", "response", "precedence", "leads_to", "ltl")
"""The property kinds the export writes; ``leads_to`` and ``ltl`` only when SPIN's LTL can say
them (see :func:`spin_formula`)."""


def spin_formula(f: Formula, atom: Callable[[Atom], str]) -> str | None:
    """``f`` in SPIN's LTL, atoms named by ``atom``; None when it has a past operator or X
    (a tick is several SPIN steps, so only stutter-invariant formulas keep their meaning)."""
    if isinstance(f, Atom):
        return atom(f) if f.expr is not None else ("true" if f.text == "true" else "false")
    if isinstance(f, Unary):
        arg = spin_formula(f.arg, atom)
        if arg is None or f.op not in ("not", "G", "F"):
            return None
        return {"not": "!", "G": "[]", "F": "<>"}[f.op] + f"({arg})"
    left, right = spin_formula(f.left, atom), spin_formula(f.right, atom)
    if left is None or right is None:
        return None
    if f.op == "W":
        return f"(({left}) U ({right}) || []({left}))"
    ops = {"and": "&&", "or": "||", "->": "->", "U": "U", "R": "V"}
    return f"(({left}) {ops[f.op]} ({right}))" if f.op in ops else None


def _temporal_ok(p: Property, assumptions: Sequence[Assumption]) -> bool:
    """Whether the export states ``p``: an LTL formula SPIN can say, in a spec without
    assumptions (SPIN's own LTL translation of fairness assumptions such as ``F G p`` and
    ``G (p -> F q)`` in a claim ran for minutes on the bundled spec without finishing)."""
    if p.kind not in ("leads_to", "ltl"):
        return True
    return not assumptions and spin_formula(p.formula, lambda _a: "a") is not None


def exported(
    properties: Iterable[Property], assumptions: Sequence[Assumption]
) -> tuple[Property, ...]:
    """The properties the export writes, in order: every kind in :data:`EXPORTED_KINDS`,
    ``leads_to``/``ltl`` only without past operators or X, in a spec without assumptions."""
    return tuple(p for p in properties if p.kind in EXPORTED_KINDS and _temporal_ok(p, assumptions))


def block_names(
    properties: Sequence[Property], assumptions: Sequence[Assumption]
) -> dict[str, tuple[str, ...]]:
    """The ``ltl`` blocks of each exported property: its own, then (response, precedence,
    leads_to) its trigger's."""
    out: dict[str, tuple[str, ...]] = {}
    seen: set[str] = set()
    for p in exported(properties, assumptions):
        base = mangle(p.name)
        triggered = p.kind in ("response", "precedence", "leads_to")
        names = (base, f"{base}__trigger") if triggered else (base,)
        for n in names:
            if n in seen:
                raise UnsupportedSpecError(
                    f"property {p.name}: its Promela name {n} is already taken by another "
                    "property (names differing only in '-' and '_' clash)"
                )
            seen.add(n)
        out[p.name] = names
    return out


# ------------------------------------------------------------------------- the translator


def _int_type(maximum: int) -> str:
    if maximum <= 1:
        return "bit"
    if maximum <= 255:
        return "byte"
    if maximum <= 32767:
        return "short"
    return "int"


class _Model:
    def __init__(self, spec: Spec, properties: Sequence[Property], expose: bool) -> None:
        self.assumptions = parse_assumptions(spec)
        chosen = exported(properties, self.assumptions)
        self.skipped = tuple(p for p in properties if p not in chosen)
        properties = chosen
        self.spec = spec
        # Atoms of the exported LTL formulas (and of the assumptions they are checked under),
        # each a bit the tick computes; by text, so that formulas share them.
        self.atoms: dict[str, ex.Expr] = {}
        temporal = [p for p in properties if p.kind in ("leads_to", "ltl")]
        for f in [p.formula for p in temporal] + (
            [x.formula for x in self.assumptions] if temporal else []
        ):
            for e in expressions(f):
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
            for n in _walk(e):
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

    def _mem_index(self, k: int, value: Value) -> int:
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
            for n in _walk(e):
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
                return _output_node(values[n.id])
            arg = _prev_arg(n)
            if arg is not None and (arg == "state" or arg in self.spec.timers):
                return ex.Name(arg)
            return None

        return ex.replace(node, fn)

    def _expand_memory(self, atom: ex.Expr) -> list[ex.Expr]:
        """``atom`` with each remembered output (or prev of it) replaced by each of its values."""
        refs: list[ex.Expr] = []
        for n in _walk(atom):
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
                    return _output_node(table[key])
                return None

            out.append(ex.replace(atom, fn))
        return out

    # ---- slots

    def _input_slot(self, name: str) -> _Slot:
        part = self.input_part[name]
        return _Slot("input", name, f"r_{name}", part.representatives)

    def _timer_slot(self, name: str, prev: bool) -> _Slot:
        t = self.timer_part[name]
        reps = tuple(t.representative(r) for r in range(t.size))
        var = f"pc_{name}" if prev else f"c_{name}"
        return _Slot("ptimer" if prev else "timer", name, var, reps, t.cuts)

    def _state_slot(self, prev: bool) -> _Slot:
        n = len(self.state_names)
        return _Slot(
            "pstate" if prev else "state", "state", "ps" if prev else "st", tuple(range(n))
        )

    def _mem_slot(self, name: str, prev: bool) -> _Slot:
        k = self.out_names.index(name)
        var = f"po_{name}" if prev else f"o_{name}"
        return _Slot("pmem" if prev else "mem", name, var, self.mem_values[k])

    def slots(self, node: ex.Expr) -> list[_Slot]:
        found: dict[str, _Slot] = {}

        def add(s: _Slot) -> None:
            found.setdefault(s.var, s)

        mem_names = {self.out_names[k] for k in self.memory}
        prev_nodes: set[int] = set()
        for n in _walk(node):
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
        leaf = self._leaf(node)
        if self.gate and ex.names(node) & self.inputs_set:
            return _and(["!inv", leaf])
        return leaf

    def _leaf(self, node: ex.Expr) -> str:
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
        return _tree(slots, tuple(table))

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
                return _not(self.formula(a))
            case ex.BoolOp(op=op, operands=ops):
                parts = [self.formula(a) for a in ops]
                return _and(parts) if op == "and" else _or(parts)
            case ex.Implies(left=a, right=b):
                return _or([_not(self.formula(a)), self.formula(b)])
        return self.atom(node)

    def part(self, node: ex.Expr) -> str:
        """A property part (its comparisons that read inputs are false on an invalid tick)."""
        return self.formula(node)

    # ---- the model text

    def render(self) -> str:
        spec = self.spec
        names = block_names(self.properties, self.assumptions)
        L: list[str] = []
        L.append(f"/* taskvet Promela export of {spec.name} ({Path(spec.file).name}) */")
        L.append(f"/* sha256 {spec.sha256} */")
        L.append("/* One loop iteration is one tick; properties are read where ticked == 1. */")
        L.append("")
        L.append("/* states: " + ", ".join(f"{k} {n}" for k, n in enumerate(self.state_names)))
        L.append("*/")
        initial = self.state_names.index(spec.initial_state)
        n_states = len(self.state_names)
        L.append(f"{_int_type(n_states - 1)} st = {initial};  /* the state after the tick */")
        # inputs
        for p in self.inputs:
            L.append(f"/* input {p.name}: {_describe_regions(p)} */")
        for p in self.inputs:
            L.append(
                f"{_int_type(p.size - 1)} r_{p.name} = 0;  /* the tick's region of {p.name} */"
            )
        for p in self.inputs:
            if p.size > 1:
                L.append(f"{_int_type(p.size - 1)} n_{p.name} = 0;  /* the next tick's choice */")
        L.append("bit inv = 0;  /* the tick's sample was invalid */")
        L.append("bit n_inv = 0;")
        L.append("bit ticked = 0;  /* at least one tick has run */")
        L.append("bit taken = 0;  /* scratch: a transition was taken this tick */")
        for t in self.timers:
            cuts = ", ".join(map(str, t.cuts)) or "none"
            L.append(
                f"{_int_type(t.saturation)} c_{t.name} = 0;  "
                f"/* ticks, saturated at {t.saturation} (cuts {cuts}) */"
            )
        for k in self.memory:
            name = self.out_names[k]
            values = ", ".join(f"{j} {_show(v)}" for j, v in enumerate(self.mem_values[k]))
            init = self._mem_index(k, self.initial_outputs[k])
            L.append(
                f"{_int_type(len(self.mem_values[k]) - 1)} o_{name} = {init};  "
                f"/* output {name}: {values} */"
            )
        # properties
        ltl: list[str] = []
        monitors: list[str] = []
        atom_bit: dict[str, str] = {}
        for k, (text, e) in enumerate(self.atoms.items()):
            atom_bit[text] = f"a{k}"
            L.append(f"bit a{k} = 0;  /* LTL atom {text} on the tick */")
            monitors.append(f"if :: ({self.part(e)}) -> a{k} = 1 :: else -> a{k} = 0 fi;")
        for prop in self.properties:
            block = names[prop.name]
            base = block[0]
            if prop.kind == "invariant":
                pred = self.formula(prop.parts[""])
                reads = bool(ex.names(prop.parts[""]) & self.inputs_set)
                if self.expose:
                    guard = "(ticked && !inv)" if reads else "ticked"
                    ltl.append(f"ltl {base} {{ [] ({guard} -> {pred}) }}")
                else:
                    ok = _or(["inv", pred]) if reads else pred
                    L.append(f"bit ok_{base} = 1;  /* invariant {prop.name} held on the tick */")
                    monitors.append(f"if :: ({ok}) -> ok_{base} = 1 :: else -> ok_{base} = 0 fi;")
                    ltl.append(f"ltl {base} {{ [] ok_{base} }}")
            elif prop.kind == "reachable":
                if self.expose:
                    ltl.append(f"ltl {base} {{ [] !(ticked && {self.part(prop.parts[''])}) }}")
                else:
                    L.append(f"bit at_{base} = 0;  /* reachable {prop.name} holds on the tick */")
                    monitors.append(
                        f"if :: ({self.part(prop.parts[''])}) -> at_{base} = 1 :: else -> "
                        f"at_{base} = 0 fi;"
                    )
                    ltl.append(f"ltl {base} {{ [] !at_{base} }}")
            elif prop.kind == "response":
                a, b = self.part(prop.parts["if"]), self.part(prop.parts["then"])
                within = prop.within or 0
                L.append(f"bit bad_{base} = 0;  /* response {prop.name} violated */")
                L.append(f"bit trig_{base} = 0;  /* its 'if' has held */")
                if within == 0:
                    monitors.append(f"if :: ({_and([a, _not(b)])}) -> bad_{base} = 1 :: else fi;")
                else:
                    none = within + 1
                    L.append(
                        f"{_int_type(none)} m_{base} = {none};  "
                        f"/* ticks since the oldest open 'if' ({none}: none open) */"
                    )
                    monitors += [
                        "if",
                        f":: bad_{base} -> skip",
                        ":: else ->",
                        "  if",
                        f"  :: ({b}) -> m_{base} = {none}",
                        "  :: else ->",
                        "    if",
                        f"    :: m_{base} == {none} -> if :: ({a}) -> m_{base} = 0 :: else fi",
                        f"    :: else -> m_{base} = m_{base} + 1",
                        "    fi;",
                        f"    if :: m_{base} == {within} -> bad_{base} = 1 :: else fi",
                        "  fi",
                        "fi;",
                    ]
                monitors.append(f"if :: ({a}) -> trig_{base} = 1 :: else fi;")
                ltl.append(f"ltl {block[0]} {{ [] !bad_{base} }}")
                ltl.append(f"ltl {block[1]} {{ [] !trig_{base} }}")
            elif prop.kind == "precedence":
                before, then = self.part(prop.parts["before"]), self.part(prop.parts["then"])
                L.append(f"bit bad_{base} = 0;  /* precedence {prop.name} violated */")
                L.append(f"bit seen_{base} = 0;  /* its 'before' has held */")
                L.append(f"bit trig_{base} = 0;  /* its 'then' has held */")
                monitors += [
                    "if",
                    f":: ({_and([then, f'!seen_{base}'])}) -> bad_{base} = 1",
                    f":: else -> if :: ({before}) -> seen_{base} = 1 :: else fi",
                    "fi;",
                    f"if :: ({then}) -> trig_{base} = 1 :: else fi;",
                ]
                ltl.append(f"ltl {block[0]} {{ [] !bad_{base} }}")
                ltl.append(f"ltl {block[1]} {{ [] !trig_{base} }}")
            elif prop.kind in ("leads_to", "ltl"):

                def bit(atom: Atom) -> str:
                    assert atom.expr is not None
                    return atom_bit[ex.unparse(atom.expr)]

                claim = spin_formula(prop.formula, bit)
                given = [spin_formula(x.formula, bit) for x in self.assumptions]
                if given:
                    claim = f"({' && '.join(f'({g})' for g in given)}) -> ({claim})"
                # From the first tick on: before it, every bit is 0 and means nothing.
                ltl.append(f"ltl {base} {{ !ticked U (ticked && ({claim})) }}")
                if prop.kind == "leads_to":
                    trigger = self.part(prop.parts["if"])
                    L.append(f"bit trig_{base} = 0;  /* its 'if' has held */")
                    monitors.append(f"if :: ({trigger}) -> trig_{base} = 1 :: else fi;")
                    ltl.append(f"ltl {block[1]} {{ [] !trig_{base} }}")
            else:
                raise UnsupportedSpecError(f"property {prop.name}: {prop.kind} has no Promela form")
        # prev values
        text_ltl = "\n".join(ltl)
        text_mon = "\n".join(monitors)
        prev_vars: list[tuple[str, str, str]] = [("ps", "st", _int_type(n_states - 1))]
        prev_vars += [(f"pc_{t.name}", f"c_{t.name}", _int_type(t.saturation)) for t in self.timers]
        prev_vars += [
            (
                f"po_{self.out_names[k]}",
                f"o_{self.out_names[k]}",
                _int_type(len(self.mem_values[k]) - 1),
            )
            for k in self.memory
        ]
        used_prev = [
            (v, src, typ) for v, src, typ in prev_vars if _uses(text_ltl, v) or _uses(text_mon, v)
        ]
        init_of = {"st": initial}
        init_of |= {
            f"o_{self.out_names[k]}": self._mem_index(k, self.initial_outputs[k])
            for k in self.memory
        }
        for v, src, typ in used_prev:
            L.append(f"{typ} {v} = {init_of.get(src, 0)};  /* prev({src}) */")
        # the tick
        body: list[str] = []
        for p in self.inputs:
            if p.size > 1:
                body.append(f"r_{p.name} = n_{p.name};")
        body.append("inv = n_inv;")
        for v, src, _ in used_prev:
            body.append(f"{v} = {src};")
        body.append("if")
        on_invalid = self.state_names.index(spec.on_invalid)
        resets = " ".join(f"c_{t.name} = 0;" for t in self.timers)
        body.append(f":: inv -> st = {on_invalid}; {resets}".rstrip())
        body.append(":: else ->")
        inner: list[str] = []
        for t in self.timers:
            w = self.rule(spec.timers[t.name].while_)
            sat = t.saturation
            if sat == 0:
                inner.append(f"c_{t.name} = 0;")
            else:
                inner.append(
                    f"if :: ({w}) -> c_{t.name} = (c_{t.name} < {sat} -> c_{t.name} + 1 : {sat})"
                    f" :: else -> c_{t.name} = 0 fi;"
                )
        for tr in spec.transitions:
            src = _index_in("st", [self.state_names.index(s) for s in tr.sources], n_states)
            guard = self.rule(tr.when)
            cond = _and(["!taken", src, guard])
            if cond == FALSE:
                inner.append(f"/* {tr.name}: never enabled */")
                continue
            target = self.state_names.index(tr.target)
            action = [f"st = {target}", "taken = 1", *(f"c_{r} = 0" for r in tr.reset)]
            inner.append(f"/* {tr.name} */")
            inner.append(f"if :: ({cond}) -> {'; '.join(action)} :: else fi;")
        inner.append("taken = 0")
        body += ["  " + line for line in inner]
        body.append("fi;")
        # remembered outputs
        for k in self.memory:
            body += self._memory_update(k)
        body += monitors
        # forget what no ltl block reads, so that ticks differing only there merge
        for p in self.inputs:
            if p.size > 1:
                body.append(f"n_{p.name} = 0;")
                if not _uses(text_ltl, f"r_{p.name}"):
                    body.append(f"r_{p.name} = 0;")
        body.append("n_inv = 0;")
        if not _uses(text_ltl, "inv"):
            body.append("inv = 0;")
        for v, _, _ in used_prev:
            if not _uses(text_ltl, v):
                body.append(f"{v} = 0;")
        body.append("ticked = 1;")
        body.append(f'printf("{TICK_MARK}\\n")')
        L.append("")
        L.append("active proctype supervisor() {")
        L.append("  do")
        L.append("  :: atomic {")
        choices = [p for p in self.inputs if p.size > 1]
        for idx, p in enumerate(choices):
            opts = " ".join(f":: n_{p.name} = {k}" for k in range(p.size))
            if idx == len(choices) - 1:
                opts += " :: n_inv = 1"
            L.append(f"       if {opts} fi;")
        if not choices:
            L.append("       if :: n_inv = 0 :: n_inv = 1 fi;")
        L.append("       d_step {")
        L += ["         " + line for line in body]
        L.append("       }")
        L.append("     }")
        L.append("  od")
        L.append("}")
        L.append("")
        for prop in self.properties:
            L.append(f"/* {prop.name} ({prop.kind}): {_comment(prop)} */")
        for prop in self.skipped:
            L.append(
                f"/* {prop.name} ({prop.kind}): not exported (past operators or X have no SPIN "
                "form; assumptions are not exported) */"
            )
        L += ltl
        return "\n".join(L) + "\n"

    def _memory_update(self, k: int) -> list[str]:
        name = self.out_names[k]
        by_value: dict[str, list[int]] = {}
        computed: list[tuple[int, Any]] = []
        for s, st in enumerate(self.spec.states.values()):
            v = st.outputs[name]
            if isinstance(v, Hold):
                continue
            if isinstance(v, str | float | bool):
                by_value.setdefault(str(self._mem_index(k, v)), []).append(s)
            else:
                computed.append((s, v))
        lines = []
        options = []
        n_states = len(self.state_names)
        for idx, states in by_value.items():
            options.append(f":: {_index_in('st', states, n_states)} -> o_{name} = {idx}")
        for s, v in computed:
            for j, value in enumerate(self.mem_values[k]):
                cond = self._leaf(ex.Compare((v, _output_node(value)), ("==",)))
                if cond != FALSE:
                    options.append(f":: (st == {s} && {cond}) -> o_{name} = {j}")
        if options:
            lines.append("if " + " ".join(options) + " :: else fi;")
        return lines


def _uses(text: str, var: str) -> bool:
    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(var)}(?![A-Za-z0-9_])", text) is not None


def _show(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def _describe_regions(p: InputPartition) -> str:
    if not p.cuts:
        return ", ".join(f"{k} {_show(v)}" for k, v in enumerate(p.representatives))
    parts = []
    for k, rep in enumerate(p.representatives):
        lo = "min" if k == 0 else repr(p.cuts[k - 1])
        hi = "max" if k == len(p.cuts) else repr(p.cuts[k])
        parts.append(f"{k} [{lo}, {hi}) e.g. {rep!r}")
    return "; ".join(parts)


def _comment(p: Property) -> str:
    text = "; ".join(f"{k}: {v}" if k else v for k, v in p.texts.items())
    if p.kind == "response":
        text += f"; within {p.within} ticks"
    return text.replace("*/", "* /")


def _tree(slots: Sequence[_Slot], table: tuple[bool, ...]) -> str:
    """The boolean function ``table`` (mixed radix over ``slots``) as a decision formula."""
    if all(table):
        return TRUE
    if not any(table):
        return FALSE
    slot, rest = slots[0], slots[1:]
    width = len(table) // slot.size
    groups: dict[tuple[bool, ...], list[int]] = {}
    for v in range(slot.size):
        groups.setdefault(table[v * width : (v + 1) * width], []).append(v)
    terms = []
    for sub, values in groups.items():
        if not any(sub):
            continue
        terms.append(_and([slot.condition(values), _tree(rest, sub) if rest else TRUE]))
    return _or(terms)


def to_promela(
    spec: Spec, properties: Sequence[Property] | None = None, *, expose: bool = False
) -> str:
    """The Promela model of ``spec``'s supervisor, with one ``ltl`` block per property.

    Parameters
    ----------
    spec
        A loaded spec.
    properties
        The properties to export; by default the spec's own (:func:`parse_properties`).
        Kinds outside :data:`EXPORTED_KINDS` are listed in a comment, not exported.
    expose
        Write invariants and reachability properties as ``ltl`` formulas over the tick's
        variables (inputs' regions, ``inv``, prev values), which then stay in SPIN's state;
        by default each is a bit the tick computes, and its block reads the bit (fewer states).

    Returns
    -------
    str
        Promela source for SPIN 6 (see the module docstring for its layout).

    Raises
    ------
    UnsupportedSpecError
        When a comparison cannot be partitioned exactly, a remembered real output is computed
        from inputs, or an output reads a timer (the cases ``taskvet check`` refuses too).
    """
    props = parse_properties(spec) if properties is None else tuple(properties)
    return _Model(spec, props, expose).render()


# ------------------------------------------------------------------------- running SPIN


Status = Literal["holds", "fails", "vacuous"]


@dataclass(frozen=True, slots=True)
class SpinVerdict:
    """SPIN's answer for one property, in taskvet's terms.

    ``ticks`` is the length of SPIN's trail in ticks (the counterexample of a failing
    invariant, response or precedence, or the witness of a reachable property), else None.
    """

    name: str
    kind: str
    status: Status
    ticks: int | None = None


def _run(cmd: Sequence[str], cwd: Path) -> str:
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)
    if done.returncode != 0 and not done.stdout:
        raise RuntimeError(f"{' '.join(cmd)} failed: {done.stderr.strip()}")
    return done.stdout + done.stderr


_ERRORS = re.compile(r"errors: (\d+)")


def _pan(binary: str, block: str, workdir: Path, pan_flags: Sequence[str]) -> int:
    """Run one verifier on one claim; the number of errors it found."""
    depth = 100_000
    while True:
        out = _run([f"./{binary}", "-N", block, f"-m{depth}", *pan_flags], workdir)
        if "max search depth too small" not in out:
            break
        depth *= 10
    m = _ERRORS.search(out)
    if m is None:
        raise RuntimeError(f"{binary} -N {block}: no verdict in its output:\n{out}")
    return int(m.group(1))


def _search(
    block: str, workdir: Path, pan_flags: Sequence[str], shortest: bool = True
) -> int | None:
    """The depth-first verdict for ``block``; on an error, the trail's length in ticks
    (counted in ``spin -t``'s replay; the breadth-first trail when ``shortest``), else None."""
    if _pan("pan_dfs", block, workdir, pan_flags) == 0:
        return None
    if (
        shortest and _pan("pan_bfs", block, workdir, pan_flags) == 0
    ):  # pragma: no cover - SPIN disagrees
        raise RuntimeError(f"{block}: depth-first search found an error, breadth-first none")
    replay = _run(["spin", "-t", "model.pml"], workdir)
    return sum(1 for line in replay.splitlines() if line.strip() == TICK_MARK)


def compile_pan(
    text: str, workdir: Path, cflags: Sequence[str] = ("-O2",), live: bool = False
) -> None:
    """Write ``text`` to ``workdir/model.pml``; build ``pan_dfs`` (``-DSAFETY``) and
    ``pan_bfs`` (``-DBFS -DSAFETY``, shortest trails) there, and with ``live`` ``pan_live``
    (acceptance cycles, for liveness), the compiles in parallel."""
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "model.pml").write_text(text)
    _run(["spin", "-a", "model.pml"], workdir)
    jobs = [
        subprocess.Popen(
            ["gcc", *cflags, *defs, "-o", name, "pan.c"],
            cwd=workdir,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, defs in (
            ("pan_dfs", ["-DSAFETY"]),
            ("pan_bfs", ["-DBFS", "-DSAFETY"]),
            *((("pan_live", []),) if live else ()),
        )
    ]
    for job in jobs:
        _, err = job.communicate()
        if job.returncode != 0:
            raise RuntimeError(f"gcc failed on pan.c: {err.strip()}")


def spin_verdicts(
    spec: Spec,
    workdir: Path,
    properties: Sequence[Property] | None = None,
    cflags: Sequence[str] = ("-O2",),
    pan_flags: Sequence[str] = ("-w20",),
    expose: bool = False,
    shortest: bool = True,
) -> tuple[SpinVerdict, ...]:
    """Export ``spec``, build SPIN's verifier in ``workdir`` and check every property.

    Parameters
    ----------
    spec
        A loaded spec.
    workdir
        A directory for ``model.pml``, ``pan.c``, ``pan`` and the trails.
    properties
        By default the spec's own.
    cflags
        gcc flags for ``pan.c`` besides ``-DSAFETY`` (and ``-DBFS``).
    pan_flags
        Flags for ``pan`` besides ``-N`` and ``-m`` (``-w20``: a 2**20-slot hash table).
    expose
        Export with formulas over the tick's variables (see :func:`to_promela`).
    shortest
        Find each trail breadth-first (shortest in ticks); False keeps the depth-first one
        (any length), which spares the breadth-first search its memory.

    Each claim is first searched depth-first (atomic ticks: only configurations are
    stored); when that finds an error, the breadth-first verifier finds the shortest trail.

    Returns
    -------
    tuple of SpinVerdict
        One per exported property (:func:`exported`), in order: ``holds`` / ``fails`` /
        ``vacuous`` as ``taskvet check`` reports them, with the trail's length in ticks.
    """
    assumptions = parse_assumptions(spec)
    props = exported(parse_properties(spec) if properties is None else properties, assumptions)
    text = to_promela(spec, props, expose=expose)
    temporal = any(p.kind in ("leads_to", "ltl") for p in props)
    compile_pan(text, workdir, cflags, live=temporal)
    names = block_names(props, assumptions)
    out = []
    for p in props:
        blocks = names[p.name]
        if len(blocks) == 2 and _search(blocks[1], workdir, pan_flags, False) is None:
            out.append(SpinVerdict(p.name, p.kind, "vacuous"))
            continue
        if p.kind in ("leads_to", "ltl"):
            # An acceptance cycle is a run that satisfies the assumptions and not the formula.
            errors = _pan("pan_live", blocks[0], workdir, [*pan_flags, "-a"])
            out.append(SpinVerdict(p.name, p.kind, "holds" if errors == 0 else "fails"))
            continue
        ticks = _search(blocks[0], workdir, pan_flags, shortest)
        if p.kind == "reachable":
            status: Status = "fails" if ticks is None else "holds"
        else:
            status = "holds" if ticks is None else "fails"
        out.append(SpinVerdict(p.name, p.kind, status, ticks))
    return tuple(out)


def verdict_table(verdicts: Iterable[SpinVerdict]) -> Mapping[str, SpinVerdict]:
    """Verdicts by property name."""
    return {v.name: v for v in verdicts}
