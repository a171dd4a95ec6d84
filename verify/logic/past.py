"""The deterministic monitor of past subformulas (``Y O H S``), carried tick by tick.

The model checker carries its memory in the product with the Büchi automaton; the runtime
monitors carry it along a trace.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from verify.logic.ltl import Atom, Binary, Formula, Unary

__all__ = ["PastMonitor"]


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


