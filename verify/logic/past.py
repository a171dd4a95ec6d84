"""The deterministic monitor of past subformulas (``Y O H S``), carried tick by tick.

The model checker carries its memory in the product with the Büchi automaton; the runtime
monitors carry it along a trace.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, TypeVar

from verify.logic.ltl import Atom, Binary, Formula, Unary

__all__ = ["PastMonitor"]

X = TypeVar("X")  # what a compiled evaluator's atoms read: a truth function, arguments, ...
Memory = tuple[bool, ...]


class PastMonitor:
    """Values of past subformulas, one tick at a time, from the previous tick's memory.

    The memory holds, for the previous tick, the value of each ``O``, ``H`` and ``S``
    subformula (before the first tick: false, true, false) and of each argument of ``Y``
    (before the first tick: false, so ``Y p`` is false on the first tick).
    """

    def __init__(self, formulas: Iterable[Formula]) -> None:
        self.stored: list[tuple[str, Formula]] = []  # ("own", O/H/S formula) or ("arg", Y's arg)
        for f in formulas:
            self._collect(f)
        self.index = {entry: k for k, entry in enumerate(self.stored)}

    def _collect(self, f: Formula) -> None:
        if isinstance(f, Unary):
            self._collect(f.arg)
            if f.op == "Y":
                self._store(("arg", f.arg))
            if f.op in ("O", "H"):
                self._store(("own", f))
        elif isinstance(f, Binary):
            self._collect(f.left)
            self._collect(f.right)
            if f.op == "S":
                self._store(("own", f))

    def _store(self, entry: tuple[str, Formula]) -> None:
        if entry not in self.stored:
            self.stored.append(entry)

    def initial(self) -> tuple[bool, ...]:
        return tuple(
            kind == "own" and isinstance(f, Unary) and f.op == "H" for kind, f in self.stored
        )

    def value(self, f: Formula, atom: Callable[[Atom], bool], memory: tuple[bool, ...]) -> bool:
        if isinstance(f, Atom):
            return atom(f)
        if isinstance(f, Unary):
            if f.op == "not":
                return not self.value(f.arg, atom, memory)
            if f.op == "Y":
                return memory[self.index[("arg", f.arg)]]
            now = self.value(f.arg, atom, memory)
            if f.op == "O":
                return now or memory[self.index[("own", f)]]
            if f.op == "H":
                return now and memory[self.index[("own", f)]]
            raise AssertionError(f.op)  # pragma: no cover
        left = self.value(f.left, atom, memory)
        right = self.value(f.right, atom, memory)
        if f.op == "and":
            return left and right
        if f.op == "or":
            return left or right
        if f.op == "->":
            return (not left) or right
        if f.op == "S":
            return right or (left and memory[self.index[("own", f)]])
        raise AssertionError(f.op)  # pragma: no cover

    def update(self, atom: Callable[[Atom], bool], memory: tuple[bool, ...]) -> tuple[bool, ...]:
        return tuple(self.value(f, atom, memory) for _kind, f in self.stored)

    def compiled(
        self, f: Formula, leaf: Callable[[Atom], Callable[[X], bool]]
    ) -> Callable[[X, Memory], bool]:
        """:meth:`value` of ``f`` as one closure, worked out once: ``leaf(atom)`` gives an
        atom's truth from what the closure is called with. The atoms must be pure (the
        closure skips what ``and``, ``or`` and ``->`` do not need)."""
        match f:
            case Atom():
                truth = leaf(f)
                return lambda x, memory: truth(x)
            case Unary(op="not", arg=a):
                fn = self.compiled(a, leaf)
                return lambda x, memory: not fn(x, memory)
            case Unary(op="Y", arg=a):
                k = self.index[("arg", a)]
                return lambda x, memory: memory[k]
            case Unary(op="O", arg=a):
                fn, k = self.compiled(a, leaf), self.index[("own", f)]
                return lambda x, memory: fn(x, memory) or memory[k]
            case Unary(op="H", arg=a):
                fn, k = self.compiled(a, leaf), self.index[("own", f)]
                return lambda x, memory: fn(x, memory) and memory[k]
            case Binary(op=op, left=a, right=b) if op in _CONNECTIVES:
                return _CONNECTIVES[op](self.compiled(a, leaf), self.compiled(b, leaf))
            case Binary(op="S", left=a, right=b):
                fa, fb, k = self.compiled(a, leaf), self.compiled(b, leaf), self.index[("own", f)]
                return lambda x, memory: fb(x, memory) or (fa(x, memory) and memory[k])
        raise AssertionError(f)  # pragma: no cover

    def compiled_update(
        self, leaf: Callable[[Atom], Callable[[X], bool]]
    ) -> Callable[[X, Memory], Memory]:
        """:meth:`update` as one closure (see :meth:`compiled`)."""
        parts = [self.compiled(f, leaf) for _kind, f in self.stored]
        return lambda x, memory: tuple([fn(x, memory) for fn in parts])


_Compiled = Callable[[Any, Memory], bool]
_CONNECTIVES: dict[str, Callable[[_Compiled, _Compiled], _Compiled]] = {
    "and": lambda fa, fb: lambda x, memory: fa(x, memory) and fb(x, memory),
    "or": lambda fa, fb: lambda x, memory: fa(x, memory) or fb(x, memory),
    "->": lambda fa, fb: lambda x, memory: (not fa(x, memory)) or fb(x, memory),
}
