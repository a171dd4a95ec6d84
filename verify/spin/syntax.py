"""Promela text: boolean formulas over small integers, the finite variables that atoms read
(slots), decision trees over them, and SPIN's LTL."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from verify.logic.ltl import Atom, Formula, Unary

__all__ = [
    "FALSE",
    "TRUE",
    "Slot",
    "SlotKind",
    "conj",
    "disj",
    "index_in",
    "int_type",
    "mangle",
    "mentions",
    "negate",
    "ranges",
    "show",
    "spin_formula",
    "tree",
]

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


def conj(parts: Iterable[str]) -> str:
    """The conjunction, simplified (constants folded, repeats dropped)."""
    out: list[str] = []
    for p in parts:
        if p == FALSE:
            return FALSE
        if p != TRUE and p not in out:
            out.append(p)
    if not out:
        return TRUE
    return out[0] if len(out) == 1 else "(" + " && ".join(out) + ")"


def disj(parts: Iterable[str]) -> str:
    """The disjunction, simplified (constants folded, repeats dropped)."""
    out: list[str] = []
    for p in parts:
        if p == TRUE:
            return TRUE
        if p != FALSE and p not in out:
            out.append(p)
    if not out:
        return FALSE
    return out[0] if len(out) == 1 else "(" + " || ".join(out) + ")"


def negate(p: str) -> str:
    """The negation, constants folded."""
    if p == TRUE:
        return FALSE
    if p == FALSE:
        return TRUE
    return f"!({p})"


def ranges(values: Iterable[int]) -> list[tuple[int, int]]:
    """Sorted runs of consecutive values, as (first, last)."""
    out: list[tuple[int, int]] = []
    for v in sorted(set(values)):
        if out and out[-1][1] == v - 1:
            out[-1] = (out[-1][0], v)
        else:
            out.append((v, v))
    return out


def index_in(var: str, values: Iterable[int], size: int) -> str:
    """``var`` (an index in 0..size-1) is one of ``values``."""
    chosen = set(values)
    if len(chosen) == size:
        return TRUE
    if not chosen:
        return FALSE
    rest = set(range(size)) - chosen
    if len(rest) == 1 and len(ranges(chosen)) > 1:
        return f"{var} != {next(iter(rest))}"

    def one(a: int, b: int) -> str:
        if a == b:
            return f"{var} == {a}"
        if a == 0:
            return f"{var} <= {b}"
        if b == size - 1:
            return f"{var} >= {a}"
        return f"({var} >= {a} && {var} <= {b})"

    return disj(one(a, b) for a, b in ranges(chosen))


SlotKind = Literal["input", "timer", "ptimer", "state", "pstate", "mem", "pmem"]


@dataclass(frozen=True, slots=True)
class Slot:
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
            return index_in(self.var, indices, self.size)
        chosen = set(indices)
        if len(chosen) == self.size:
            return TRUE
        terms = []
        for a, b in ranges(chosen):
            lo = 0 if a == 0 else self.cuts[a - 1]
            parts = [f"{self.var} >= {lo}"] if lo > 0 else []
            if b < self.size - 1:
                parts.append(f"{self.var} < {self.cuts[b]}")
            terms.append(conj(parts))
        return disj(terms)



def ident(name: str) -> str:
    """A spec name as part of a Promela identifier: a component's ``gate.moving`` becomes
    ``gate__moving`` (Promela names have no dots)."""
    return name.replace(".", "__")


def mangle(name: str) -> str:
    """A property name as a Promela identifier (``-`` becomes ``_``)."""
    out = name.replace("-", "_")
    while out in _RESERVED:
        out += "_"
    return out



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
        # The dual of p W q: SPIN's translator handles it in a scope and negated, where
        # (p U q) || [](p) did not finish in minutes.
        return f"!((!({right})) U (!({left}) && !({right})))"
    ops = {"and": "&&", "or": "||", "->": "->", "U": "U", "R": "V"}
    return f"(({left}) {ops[f.op]} ({right}))" if f.op in ops else None



def int_type(maximum: int) -> str:
    """The smallest Promela integer type that holds 0..maximum."""
    if maximum <= 1:
        return "bit"
    if maximum <= 255:
        return "byte"
    if maximum <= 32767:
        return "short"
    return "int"


def mentions(text: str, var: str) -> bool:
    """Whether Promela ``text`` reads the identifier ``var``."""
    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(var)}(?![A-Za-z0-9_])", text) is not None


def show(v: Any) -> str:
    """A value as a comment shows it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)



def tree(slots: Sequence[Slot], table: tuple[bool, ...]) -> str:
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
        terms.append(conj([slot.condition(values), tree(rest, sub) if rest else TRUE]))
    return disj(terms)
