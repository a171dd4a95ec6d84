"""Linear temporal logic over the supervisor's ticks, with past operators.

A formula combines *atoms* (expressions of the spec language, evaluated on a tick as any
property is) with ``not and or ->`` and the temporal operators

========  ===========================================  ========  ==========================
future    meaning                                      past      meaning
========  ===========================================  ========  ==========================
``X p``   p on the next tick                           ``Y p``   p on the previous tick
``F p``   p now or later                               ``O p``   p now or earlier (once)
``G p``   p now and always                             ``H p``   p now and always before
``p U q`` q eventually, p until then                   ``p S q`` q once, p ever since
``p R q`` q until and including p (or forever)
``p W q`` p until q, or p forever
========  ===========================================  ========  ==========================

    >>> from automaton import load
    >>> f = parse_ltl("G (alpha <= T_l -> state == ERR)", load("specs/pick_and_place.yaml"))
    >>> f
    Unary(op='G', arg=Atom(text='(alpha <= T_l -> state == ERR)'))

The model checker uses the standard automata-theoretic method: the negation of the formula
(under the spec's assumptions) becomes a generalised Büchi automaton (Gerth, Peled, Vardi and
Wolper's tableau); past subformulas are computed by a deterministic monitor carried in the
product; the product with the abstraction is searched for a reachable accepting cycle, which is
a counterexample lasso (a prefix, then a loop). ``G``/``F`` name temporal operators where a
formula is expected; inside a comparison (``state == G``) they are state names.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from automaton import Spec
from automaton import expr as ex
from automaton.analysis import over_product, scope_of
from automaton.expr import ExprError, Parser

__all__ = [
    "FALSE",
    "TRUE",
    "Atom",
    "Binary",
    "Buchi",
    "Formula",
    "Past",
    "Unary",
    "atoms",
    "buchi",
    "check_prev",
    "expressions",
    "future_free",
    "nnf",
    "parse_ltl",
    "state_formula",
    "state_value",
]

UNARY = frozenset({"G", "F", "X", "Y", "O", "H"})
BINARY = frozenset({"U", "R", "W", "S"})
PAST = frozenset({"Y", "O", "H", "S"})


@dataclass(frozen=True, slots=True)
class Atom:
    text: str
    expr: ex.Expr | None = None  # None for the constants true / false

    def __repr__(self) -> str:
        return f"Atom(text={self.text!r})"


@dataclass(frozen=True, slots=True)
class Unary:
    op: str  # G F X Y O H not
    arg: Formula


@dataclass(frozen=True, slots=True)
class Binary:
    op: str  # U R W S and or ->
    left: Formula
    right: Formula


Formula = Atom | Unary | Binary
TRUE = Atom("true", ex.Literal_(True))
FALSE = Atom("false", ex.Literal_(False))


class _LTLParser(Parser):
    """The expression parser, with temporal levels above comparisons."""

    def formula(self) -> Formula:
        if self.peek().kind == "end":
            raise ExprError("empty formula", 0)
        f = self.ltl_implies()
        tok = self.peek()
        if tok.kind != "end":
            raise ExprError(f"unexpected {tok.text!r} after a complete formula", tok.offset)
        return f

    def ltl_implies(self) -> Formula:
        left = self.ltl_or()
        if self.at("->"):
            self.take()
            return Binary("->", left, self.ltl_implies())
        return left

    def ltl_or(self) -> Formula:
        f = self.ltl_and()
        while self.at("or"):
            self.take()
            f = Binary("or", f, self.ltl_and())
        return f

    def ltl_and(self) -> Formula:
        f = self.ltl_binary()
        while self.at("and"):
            self.take()
            f = Binary("and", f, self.ltl_binary())
        return f

    def ltl_binary(self) -> Formula:
        left = self.ltl_unary()
        tok = self.peek()
        if tok.kind == "name" and tok.text in BINARY:
            self.take()
            return Binary(tok.text, left, self.ltl_binary())
        return left

    def ltl_unary(self) -> Formula:
        tok = self.peek()
        if tok.kind == "name" and tok.text == "not":
            self.take()
            return Unary("not", self.ltl_unary())
        if tok.kind == "name" and tok.text in UNARY:
            nxt = self.tokens[self.pos + 1]
            if not (nxt.kind == "op" and nxt.text in ex.COMPARISONS):
                self.take()
                return Unary(tok.text, self.ltl_unary())
        return self.ltl_primary()

    def ltl_primary(self) -> Formula:
        start = self.pos
        if self.at("("):
            try:  # an atom that starts with a parenthesis: (a + b) > 1
                atom = self.atom_here()
                if self._continues() and not self._temporal_between(start, self.pos):
                    return atom
            except ExprError:
                pass
            self.pos = start
            self.take()
            f = self.ltl_implies()
            self.expect(")")
            return f
        return self.atom_here()

    def _temporal_between(self, first: int, last: int) -> bool:
        """Whether tokens[first:last] hold a temporal operator (not a state name in a test)."""
        for k in range(first, last):
            tok = self.tokens[k]
            if tok.kind == "name" and tok.text in UNARY | BINARY:
                before = self.tokens[k - 1].text if k > 0 else ""
                if before not in (*ex.COMPARISONS, "[", ","):
                    return True
        return False

    def _continues(self) -> bool:
        tok = self.peek()
        return tok.kind == "end" or (
            tok.kind in ("op", "name") and tok.text in (")", "and", "or", "->", *BINARY)
        )

    def atom_here(self) -> Formula:
        first = self.peek().offset
        node = self.compare()
        end = self.peek().offset
        text = self.text[first:end].strip()
        if isinstance(node, ex.Literal_):
            return TRUE if node.value else FALSE
        return Atom(text, node)


def check_prev(node: ex.Expr, spec: Spec) -> None:
    """``prev`` takes a state, output or timer name (inputs: not yet);
    :class:`~automaton.expr.ExprError` otherwise."""
    for n in ex.walk(node):
        if isinstance(n, ex.Call) and n.func == "prev":
            (arg,) = n.args
            if not isinstance(arg, ex.Name) or not (
                arg.id == "state" or arg.id in spec.outputs or arg.id in spec.timers
            ):
                raise ex.ExprError(
                    "prev() takes the name of the state, an output or a timer", n.offset
                )


def parse_ltl(text: str, spec: Spec) -> Formula:
    """Parse and type-check ``text``; :class:`~automaton.expr.ExprError` on a problem."""
    f = _LTLParser(text).formula()
    scope = scope_of(spec, outputs=True)
    for atom in atoms(f):
        if atom.expr is not None:
            try:
                ex.check(atom.expr, scope, functions=frozenset({"prev"}))
                check_prev(atom.expr, spec)
            except ExprError as exc:
                start = text.find(atom.text)
                raise ExprError(exc.message, max(start, 0) + exc.offset) from None
    _check_past(f)
    return _over_product(f, spec)


def _over_product(f: Formula, spec: Spec) -> Formula:
    if isinstance(f, Atom):
        return f if f.expr is None else Atom(f.text, over_product(f.expr, spec))
    if isinstance(f, Unary):
        return Unary(f.op, _over_product(f.arg, spec))
    return Binary(f.op, _over_product(f.left, spec), _over_product(f.right, spec))


def atoms(f: Formula) -> Iterable[Atom]:
    """Every atom occurrence of ``f``, left to right."""
    if isinstance(f, Atom):
        yield f
    elif isinstance(f, Unary):
        yield from atoms(f.arg)
    else:
        yield from atoms(f.left)
        yield from atoms(f.right)


def future_free(f: Formula) -> bool:
    """Whether ``f`` has no future operator (so it has a value on every finite prefix)."""
    if isinstance(f, Atom):
        return True
    if isinstance(f, Unary):
        return f.op not in ("G", "F", "X") and future_free(f.arg)
    return f.op not in ("U", "R", "W") and future_free(f.left) and future_free(f.right)


def _check_past(f: Formula) -> None:
    if _is_past(f) and not future_free(f):
        raise ExprError("past operators (Y O H S) may contain only atoms and past operators", 0)
    if isinstance(f, Unary):
        _check_past(f.arg)
    elif isinstance(f, Binary):
        _check_past(f.left)
        _check_past(f.right)


def expressions(f: Formula) -> list[ex.Expr]:
    """The atoms' expressions, for the abstraction's partition."""
    return [a.expr for a in atoms(f) if a.expr is not None]


# ---------------------------------------------------------------------------- normal form

# After nnf(): Atom, Unary("not", Atom | Past), Binary and/or/U/R, Unary X, and Past nodes
# (a past subformula as a whole, evaluated by the monitor) as literals.


@dataclass(frozen=True, slots=True)
class Past:
    formula: Formula


def _is_past(f: Formula) -> bool:
    return (isinstance(f, Unary) and f.op in PAST) or (isinstance(f, Binary) and f.op in PAST)


def nnf(f: Formula, negate: bool = False) -> Any:
    """Negation normal form with G, F, W, -> expanded; past subformulas stay whole."""
    if _is_past(f):
        lit: Any = Past(f)
        return Unary("not", lit) if negate else lit
    if isinstance(f, Atom):
        if f.expr is not None and isinstance(f.expr, ex.Literal_):
            return FALSE if f.expr.value == negate else TRUE
        return Unary("not", f) if negate else f
    if isinstance(f, Unary):
        if f.op == "not":
            return nnf(f.arg, not negate)
        if f.op == "X":
            return Unary("X", nnf(f.arg, negate))
        if f.op == "G":  # G p = false R p
            return nnf(Binary("R", FALSE, f.arg), negate)
        if f.op == "F":  # F p = true U p
            return nnf(Binary("U", TRUE, f.arg), negate)
        raise AssertionError(f.op)  # pragma: no cover
    op = f.op
    if op == "->":
        return nnf(Binary("or", Unary("not", f.left), f.right), negate)
    if op == "W":  # p W q = q R (p or q)
        return nnf(Binary("R", f.right, Binary("or", f.left, f.right)), negate)
    if op in ("and", "or"):
        flipped = {"and": "or", "or": "and"}[op] if negate else op
        return Binary(flipped, nnf(f.left, negate), nnf(f.right, negate))
    if op in ("U", "R"):
        flipped = {"U": "R", "R": "U"}[op] if negate else op
        return Binary(flipped, nnf(f.left, negate), nnf(f.right, negate))
    raise AssertionError(op)  # pragma: no cover


# ---------------------------------------------------------------------------- GPVW tableau


@dataclass
class _Node:
    incoming: set[int]
    new: set[Any]
    old: set[Any]
    next: set[Any]


def _is_literal(f: Any) -> bool:
    return isinstance(f, Atom | Past) or (isinstance(f, Unary) and f.op == "not")


def _negation(f: Any) -> Any:
    if isinstance(f, Unary) and f.op == "not":
        return f.arg
    return Unary("not", f)


@dataclass(frozen=True)
class Buchi:
    """Nodes with their literals, the initial ones, edges, and acceptance sets (one per U)."""

    literals: list[frozenset[Any]]
    initial: frozenset[int]
    successors: list[list[int]]
    accepting: list[frozenset[int]]


def buchi(formula: Any) -> Buchi:
    init = -1
    done: list[_Node] = []

    def expand(node: _Node) -> None:
        stack = [node]
        while stack:
            q = stack.pop()
            if not q.new:
                for r in done:
                    if r.old == q.old and r.next == q.next:
                        r.incoming |= q.incoming
                        break
                else:
                    done.append(q)
                    stack.append(_Node({len(done) - 1}, set(q.next), set(), set()))
                continue
            eta = q.new.pop()
            if eta == FALSE:
                continue
            if eta == TRUE:
                stack.append(q)
                continue
            if _is_literal(eta):
                if _negation(eta) in q.old:
                    continue
                q.old.add(eta)
                stack.append(q)
                continue
            if isinstance(eta, Unary) and eta.op == "X":
                q.old.add(eta)
                q.next.add(eta.arg)
                stack.append(q)
                continue
            assert isinstance(eta, Binary)
            q.old.add(eta)
            a, b = eta.left, eta.right
            if eta.op == "and":
                q.new |= {a, b} - q.old
                stack.append(q)
                continue
            left: tuple[set[Any], set[Any]]
            right: tuple[set[Any], set[Any]]
            if eta.op == "or":
                left, right = ({a}, set()), ({b}, set())
            elif eta.op == "U":  # a U b = b or (a and X(a U b))
                left, right = ({a}, {eta}), ({b}, set())
            else:  # R: a R b = b and (a or X(a R b))
                left, right = ({b}, {eta}), ({a, b}, set())
            for new, nxt in (left, right):
                stack.append(
                    _Node(set(q.incoming), q.new | (new - q.old), set(q.old), q.next | nxt)
                )

    expand(_Node({init}, {formula}, set(), set()))
    literals = [frozenset(f for f in q.old if _is_literal(f)) for q in done]
    initial = frozenset(k for k, q in enumerate(done) if init in q.incoming)
    successors: list[list[int]] = [[] for _ in done]
    for k, q in enumerate(done):
        for src in q.incoming:
            if src != init:
                successors[src].append(k)
    untils = {f for q in done for f in q.old if isinstance(f, Binary) and f.op == "U"}
    accepting = [
        frozenset(k for k, q in enumerate(done) if u not in q.old or u.right in q.old)
        for u in sorted(untils, key=repr)
    ]
    return _quotient(
        Buchi(literals, initial, successors, accepting or [frozenset(range(len(done)))])
    )


def _quotient(b: Buchi) -> Buchi:
    """Merge bisimilar nodes (same literals, same acceptance, same successor blocks).

    The quotient accepts the same runs: merged nodes are interchangeable step by step.
    """
    n = len(b.literals)
    member = [tuple(k in acc for acc in b.accepting) for k in range(n)]
    labels: dict[Any, int] = {}
    block = [labels.setdefault((b.literals[k], member[k]), len(labels)) for k in range(n)]
    while True:
        signatures: dict[Any, int] = {}
        refined = [
            signatures.setdefault(
                (block[k], frozenset(block[j] for j in b.successors[k])), len(signatures)
            )
            for k in range(n)
        ]
        if len(signatures) == len(set(block)):
            break
        block = refined
    size = max(block) + 1 if block else 0
    literals: list[frozenset[Any]] = [frozenset()] * size
    successors: list[set[int]] = [set() for _ in range(size)]
    for k in range(n):
        literals[block[k]] = b.literals[k]
        successors[block[k]].update(block[j] for j in b.successors[k])
    return Buchi(
        literals,
        frozenset(block[k] for k in b.initial),
        [sorted(s) for s in successors],
        [frozenset(block[k] for k in acc) for acc in b.accepting],
    )



def state_formula(f: Formula) -> bool:
    """Whether ``f`` has no temporal operator (a condition on one tick)."""
    if isinstance(f, Atom):
        return True
    if isinstance(f, Unary):
        return f.op == "not" and state_formula(f.arg)
    return f.op in ("and", "or", "->") and state_formula(f.left) and state_formula(f.right)


def state_value(f: Formula, look: Callable[[Atom], bool]) -> bool:
    """The value of the state formula ``f`` on one tick, given its atoms' values."""
    if isinstance(f, Atom):
        return look(f)
    if isinstance(f, Unary):
        return not state_value(f.arg, look)
    left, right = state_value(f.left, look), state_value(f.right, look)
    return {"and": left and right, "or": left or right, "->": (not left) or right}[f.op]
