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

from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from automaton import Spec
from automaton import expr as ex
from automaton.expr import ExprError, _Parser

from .abstraction import Abstraction, Edge

__all__ = ["Atom", "Binary", "Formula", "Unary", "lasso", "parse_ltl"]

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


class _LTLParser(_Parser):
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


def parse_ltl(text: str, spec: Spec) -> Formula:
    """Parse and type-check ``text``; :class:`~automaton.expr.ExprError` on a problem."""
    from .properties import _check_prev, _scope

    f = _LTLParser(text).formula()
    scope = _scope(spec)
    for atom in _atoms(f):
        if atom.expr is not None:
            try:
                ex.check(atom.expr, scope, functions=frozenset({"prev"}))
                _check_prev(atom.expr, spec)
            except ExprError as exc:
                start = text.find(atom.text)
                raise ExprError(exc.message, max(start, 0) + exc.offset) from None
    _check_past(f)
    return f


def _atoms(f: Formula) -> Iterable[Atom]:
    if isinstance(f, Atom):
        yield f
    elif isinstance(f, Unary):
        yield from _atoms(f.arg)
    else:
        yield from _atoms(f.left)
        yield from _atoms(f.right)


def _future_free(f: Formula) -> bool:
    if isinstance(f, Atom):
        return True
    if isinstance(f, Unary):
        return f.op not in ("G", "F", "X") and _future_free(f.arg)
    return f.op not in ("U", "R", "W") and _future_free(f.left) and _future_free(f.right)


def _check_past(f: Formula) -> None:
    if _is_past(f) and not _future_free(f):
        raise ExprError("past operators (Y O H S) may contain only atoms and past operators", 0)
    if isinstance(f, Unary):
        _check_past(f.arg)
    elif isinstance(f, Binary):
        _check_past(f.left)
        _check_past(f.right)


def expressions(f: Formula) -> list[ex.Expr]:
    """The atoms' expressions, for the abstraction's partition."""
    return [a.expr for a in _atoms(f) if a.expr is not None]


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


# ---------------------------------------------------------------------------- past monitor


class _PastMonitor:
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


# ---------------------------------------------------------------------------- emptiness

Lasso = tuple[list[tuple[int, Edge]], int]  # the path of edges and where its loop starts
Step = tuple[Any, int, Edge, int]  # (next product node, configuration, edge, literal bits)


def state_formula(f: Formula) -> bool:
    """Whether ``f`` has no temporal operator (a condition on one tick)."""
    if isinstance(f, Atom):
        return True
    if isinstance(f, Unary):
        return f.op == "not" and state_formula(f.arg)
    return f.op in ("and", "or", "->") and state_formula(f.left) and state_formula(f.right)


def _state_value(f: Formula, look: Callable[[Atom], bool]) -> bool:
    if isinstance(f, Atom):
        return look(f)
    if isinstance(f, Unary):
        return not _state_value(f.arg, look)
    left, right = _state_value(f.left, look), _state_value(f.right, look)
    return {"and": left and right, "or": left or right, "->": (not left) or right}[f.op]


def lasso(
    a: Abstraction,
    formula: Formula,
    atom_values: Callable[[Atom, int], Sequence[bool]],
    justice: Sequence[Formula] = (),
    persistence: Sequence[Formula] = (),
    responses: Sequence[tuple[Formula, Formula]] = (),
) -> Lasso | None:
    """A run of the abstraction satisfying ``formula``, as a lasso; None when there is none.

    ``responses`` are pairs ``(p, q)`` of state formulas, each a loop condition: the loop has
    a tick where q holds, or none where p does (a Streett pair). For ``G (p -> F q)`` this
    over-approximates the runs (a ``p`` in the prefix may stay unanswered), so a result of
    None proves the formula under that assumption; a lasso found this way needs confirming.

    ``atom_values(atom, cfg)`` gives the atom's value on each edge of configuration ``cfg``
    (callers memoise it across formulas that share atoms).

    ``justice`` (``G F p``) and ``persistence`` (``F G p``) conditions, each ``p`` a state
    formula, restrict the runs as fairness constraints on the loop rather than through the
    automaton, which keeps the product small.
    """
    automaton = buchi(nnf(formula))
    monitor = _PastMonitor([formula])
    fair = [*justice, *persistence, *(f for pair in responses for f in pair)]
    occurrences = [x for f in (formula, *fair) for x in _atoms(f) if x != TRUE and x != FALSE]
    distinct = {x: k for k, x in enumerate(dict.fromkeys(occurrences))}
    atoms = list(distinct)
    index = {id(x): distinct[x] for x in occurrences}  # every occurrence, by identity
    pasts: list[Formula] = []
    # Each node's literals as indices into [atom values..., past-literal values...].
    checks: list[tuple[int, int, bool]] = []  # (required bits, forbidden bits, impossible)
    for lits in automaton.literals:
        pos: list[int] = []
        neg: list[int] = []
        impossible = False
        for lit in lits:
            negative = isinstance(lit, Unary) and lit.op == "not"
            base = lit.arg if negative else lit
            if base in (TRUE, FALSE):
                impossible |= (base == TRUE) == negative
                continue
            if isinstance(base, Past):
                if base.formula not in pasts:
                    pasts.append(base.formula)
                k = len(atoms) + pasts.index(base.formula)
            else:
                k = index[id(base)]
            (neg if negative else pos).append(k)
        checks.append((sum(1 << k for k in pos), sum(1 << k for k in neg), impossible))
    values: dict[int, list[tuple[bool, ...]]] = {}  # atom values per configuration, per edge
    vectors: dict[tuple[int, tuple[bool, ...]], list[tuple[Edge, int, Any]]] = {}

    def atom_lookup(vals: tuple[bool, ...]) -> Callable[[Atom], bool]:
        return lambda x: (
            x is TRUE or x == TRUE or (x is not FALSE and x != FALSE and vals[index[id(x)]])
        )

    def edge_vectors(cfg: int, memory: tuple[bool, ...]) -> list[tuple[Edge, int, Any]]:
        """The edges of ``cfg`` that differ for the formula: edge, literal values, next memory.

        Edges to the same configuration with the same literal values are interchangeable for
        the product; the first (smallest class) stands for them.
        """
        key = (cfg, memory)
        got = vectors.get(key)
        if got is None:
            if cfg not in values:
                columns = [atom_values(x, cfg) for x in atoms]
                values[cfg] = (
                    list(zip(*columns, strict=True)) if columns else [()] * len(a.edges[cfg])
                )
            seen: dict[Any, tuple[Edge, int, Any]] = {}
            for edge, vals in zip(a.edges[cfg], values[cfg], strict=True):
                look = atom_lookup(vals)
                past_vals = tuple(monitor.value(f, look, memory) for f in pasts)
                nxt = monitor.update(look, memory) if monitor.stored else memory
                fair_vals = (
                    *(_state_value(f, look) for f in justice),
                    all(_state_value(f, look) for f in persistence),
                    *(_state_value(f, look) for pair in responses for f in pair),
                )
                bits = sum(1 << k for k, v in enumerate(vals + past_vals + fair_vals) if v)
                seen.setdefault((edge.target, bits, nxt), (edge, bits, nxt))
            got = vectors[key] = list(seen.values())
        return got

    # Product states: (configuration after the tick, monitor memory, automaton node).
    Node = tuple[int, tuple[bool, ...], int]
    parent: dict[Node, tuple[Node | None, int, Edge]] = {}
    graph: dict[Node, list[Step]] = {}
    queue: deque[Node] = deque()
    first_fair = len(atoms) + len(pasts)
    justice_bits = [1 << (first_fair + k) for k in range(len(justice))]
    persist_bit = 1 << (first_fair + len(justice))
    pair_bits = [
        (1 << (first_fair + len(justice) + 1 + 2 * k), 1 << (first_fair + len(justice) + 2 + 2 * k))
        for k in range(len(responses))
    ]

    def successors(cfg: int, memory: tuple[bool, ...], nodes: Iterable[int]) -> list[Step]:
        out = []
        tests = [(q, *checks[q][:2]) for q in nodes if not checks[q][2]]
        for edge, bits, new_memory in edge_vectors(cfg, memory):
            target = edge.target
            for q, need, forbid in tests:
                if bits & need == need and not bits & forbid:
                    out.append(((target, new_memory, q), cfg, edge, bits))
        return out

    for node, cfg, edge, _bits in successors(0, monitor.initial(), automaton.initial):
        if node not in parent:
            parent[node] = (None, cfg, edge)
            queue.append(node)
    while queue:
        node = queue.popleft()
        cfg, memory, q = node
        graph[node] = successors(cfg, memory, automaton.successors[q])
        for nxt, i, edge, _bits in graph[node]:
            if nxt not in parent:
                parent[nxt] = (node, i, edge)
                queue.append(nxt)

    # The loop may use only ticks where every persistence condition holds.
    loop_graph = (
        graph
        if not persistence
        else {
            node: [step for step in steps if step[3] & persist_bit] for node, steps in graph.items()
        }
    )
    # Accepting strongly connected components: reachable, non-trivial, meeting every
    # acceptance set, and with a tick of each justice condition inside.
    order = {node: k for k, node in enumerate(parent)}  # breadth-first discovery order
    best: Lasso | None = None
    work = deque((members, loop_graph) for members in _components(loop_graph))
    while work:
        members, sub = work.popleft()
        start = min(members, key=order.__getitem__)
        inside = [step for n in members for step in sub[n] if step[0] in members]
        if not inside:
            continue
        if not all(any(n[2] in acc for n in members) for acc in automaton.accepting):
            continue
        if not all(any(step[3] & bit for step in inside) for bit in justice_bits):
            continue
        # A response pair whose p occurs in the loop but q never: the loop may not use p.
        banned = 0
        for p_bit, q_bit in pair_bits:
            if any(st[3] & p_bit for st in inside) and not any(st[3] & q_bit for st in inside):
                banned |= p_bit
        if banned:
            smaller = {
                n: [st for st in sub[n] if st[0] in members and not st[3] & banned] for n in members
            }
            work.extend((part, smaller) for part in _components(smaller))
            continue
        prefix = _prefix(parent, start)
        if best is not None and len(prefix) >= len(best[0]):
            continue
        goals = [_node_goal(acc) for acc in automaton.accepting]
        goals += [_edge_goal(bit) for bit in justice_bits]
        goals += [
            _edge_goal(q_bit) for p_bit, q_bit in pair_bits if any(st[3] & p_bit for st in inside)
        ]
        loop = _cycle(sub, members, start, goals)
        if best is None or len(prefix) + len(loop) < len(best[0]):
            best = (prefix + loop, len(prefix))
    return best


def _node_goal(acc: frozenset[int]) -> Callable[[Step], bool]:
    """A step into an automaton node of the acceptance set ``acc``."""
    return lambda step: step[0][2] in acc


def _edge_goal(bit: int) -> Callable[[Step], bool]:
    """A step whose tick meets the justice condition at ``bit``."""
    return lambda step: bool(step[3] & bit)


def _components(graph: dict[Any, list[Step]]) -> list[set[Any]]:
    """Strongly connected components (Tarjan's algorithm, iterative)."""
    index: dict[Any, int] = {}
    low: dict[Any, int] = {}
    on_stack: set[Any] = set()
    stack: list[Any] = []
    out: list[set[Any]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(graph[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, it = work[-1]
            advanced = False
            for nxt, _i, _e, _b in it:
                if nxt not in graph:
                    continue
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(graph[nxt])))
                    advanced = True
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            if advanced:
                continue
            work.pop()
            if work:
                parent_node = work[-1][0]
                low[parent_node] = min(low[parent_node], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                out.append(component)
    return out


def _prefix(parent: dict[Any, tuple[Any, int, Edge]], node: Any) -> list[tuple[int, Edge]]:
    path = []
    while node is not None:
        back, i, edge = parent[node]
        path.append((i, edge))
        node = back
    return path[::-1]


def _path(
    graph: dict[Any, list[Step]],
    members: set[Any],
    source: Any,
    goal: Callable[[Step], bool],
) -> tuple[list[tuple[int, Edge]], Any]:
    """The shortest non-empty path within ``members`` from ``source`` whose last step meets
    ``goal``; the path and the node it ends in."""
    parent: dict[Any, tuple[Any, int, Edge]] = {}
    queue: deque[Any] = deque([source])
    seen = {source}
    while queue:
        node = queue.popleft()
        for step in graph[node]:
            nxt, i, edge, _bits = step
            if nxt not in members:
                continue
            if goal(step):
                steps = [(i, edge)]
                cur = node
                while cur != source:
                    prev, pi, pe = parent[cur]
                    steps.append((pi, pe))
                    cur = prev
                return steps[::-1], nxt
            if nxt not in seen:
                seen.add(nxt)
                parent[nxt] = (node, i, edge)
                queue.append(nxt)
    raise AssertionError("a strongly connected component reaches all its members")


def _cycle(
    graph: dict[Any, list[Step]],
    members: set[Any],
    start: Any,
    goals: list[Callable[[Step], bool]],
) -> list[tuple[int, Edge]]:
    """A cycle from ``start`` within ``members`` meeting each goal on the way, back to start."""
    loop: list[tuple[int, Edge]] = []
    here = start
    for goal in goals:
        steps, here = _path(graph, members, here, goal)
        loop += steps
    if here != start or not loop:
        steps, _ = _path(graph, members, here, lambda step: step[0] == start)
        loop += steps
    return loop
