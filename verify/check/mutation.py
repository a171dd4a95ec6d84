"""Mutation adequacy: how much of the automaton's logic does the property suite pin down?

Each *mutant* is the spec with one small fault in its logic: a transition dropped, retargeted or
swapped with its neighbour, a comparison's boundary moved (``<=`` into ``<`` and back), a
parameter nudged in the guards (a tenth of its value, or one tick for a timer threshold), or a
timer reset dropped. The properties stay as written. A mutant is *killed* when some property or
built-in check that holds on the spec does not hold on it; a mutant that survives is either
equivalent to the spec or a hole in the suite.

    >>> from automaton import load
    >>> kinds = {m.name.split("_")[0] for m in mutants(load("specs/pick_and_place.yaml"))}
    >>> sorted(kinds)
    ['boundary', 'drop', 'keep', 'nudge', 'retarget', 'swap']
"""

from __future__ import annotations

import dataclasses
import gc
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from fractions import Fraction
from multiprocessing import get_context
from typing import Any

import numpy as np

from automaton import Spec, UnsupportedSpecError
from automaton import expr as ex
from automaton.model import Transition
from verify.check.abstraction import Abstraction
from verify.check.checker import Report, abstraction_of, check, results
from verify.check.evaluator import Evaluator

__all__ = ["Mutant", "MutationRun", "mutants", "mutation_run"]

_FLIP = {"<=": "<", "<": "<=", ">=": ">", ">": ">=", "==": "!=", "!=": "=="}


@dataclass(frozen=True, slots=True)
class Mutant:
    name: str
    description: str
    spec: Spec


@dataclass(frozen=True, slots=True)
class MutationRun:
    """``score`` is killed over non-equivalent mutants; an *equivalent* mutant has the very same
    abstraction as the spec (e.g. two transitions swapped that are never enabled together)."""

    total: int
    killed: tuple[str, ...]
    survivors: tuple[Mutant, ...]
    killed_by: dict[str, tuple[str, ...]]  # the first result that broke, cheapest first
    equivalent: tuple[str, ...] = ()

    @property
    def score(self) -> float:
        judged = self.total - len(self.equivalent)
        return len(self.killed) / judged if judged else 1.0

    def to_json(self) -> dict[str, object]:
        return {
            "total": self.total,
            "killed": len(self.killed),
            "equivalent": list(self.equivalent),
            "score": round(self.score, 4),
            "survivors": [{"name": m.name, "description": m.description} for m in self.survivors],
            "killed_by": {k: list(v) for k, v in self.killed_by.items()},
        }


def _with_transitions(spec: Spec, transitions: list[Transition]) -> Spec:
    renumbered = tuple(dataclasses.replace(t, index=k) for k, t in enumerate(transitions))
    return dataclasses.replace(spec, transitions=renumbered)


def _compare_sites(node: ex.Expr) -> int:
    match node:
        case ex.Compare(operands=ops, ops=cmps):
            return len(cmps) + sum(_compare_sites(o) for o in ops)
        case ex.Not(operand=a) | ex.Neg(operand=a):
            return _compare_sites(a)
        case ex.BoolOp(operands=ops):
            return sum(_compare_sites(o) for o in ops)
        case ex.Implies(left=a, right=b) | ex.BinOp(left=a, right=b):
            return _compare_sites(a) + _compare_sites(b)
    return 0


def _flip_site(node: ex.Expr, site: int) -> tuple[ex.Expr, int, str | None]:
    """``node`` with its ``site``-th comparison operator flipped; (new, sites left, change)."""
    match node:
        case ex.Compare(operands=ops, ops=cmps):
            new_ops = list(ops)
            changed: str | None = None
            for k, o in enumerate(ops):
                new_ops[k], site, c = _flip_site(o, site)
                changed = changed or c
            new_cmps = list(cmps)
            for k, op in enumerate(cmps):
                if site == 0 and changed is None:
                    new_cmps[k] = _FLIP[op]
                    changed = f"{op} -> {_FLIP[op]}"
                site -= 1
            return ex.Compare(tuple(new_ops), tuple(new_cmps), node.offset), site, changed
        case ex.Not(operand=a):
            a2, site, c = _flip_site(a, site)
            return ex.Not(a2, node.offset), site, c
        case ex.BoolOp(op=op, operands=ops):
            out = []
            changed = None
            for o in ops:
                o2, site, c = _flip_site(o, site)
                out.append(o2)
                changed = changed or c
            return ex.BoolOp(op, tuple(out), node.offset), site, changed
        case ex.Implies(left=a, right=b):
            a2, site, c1 = _flip_site(a, site)
            b2, site, c2 = _flip_site(b, site)
            return ex.Implies(a2, b2, node.offset), site, c1 or c2
    return node, site, None


def _replace_name(node: ex.Expr, name: str, value: Fraction) -> ex.Expr:
    return ex.replace(
        node, lambda n: ex.Num(value, n.offset) if isinstance(n, ex.Name) and n.id == name else None
    )


def mutants(spec: Spec) -> Iterator[Mutant]:
    """Every first-order mutant of the spec's logic, in a fixed order."""
    trs = list(spec.transitions)
    states = spec.state_names
    for k, tr in enumerate(trs):
        yield Mutant(
            f"drop_{tr.name}",
            f"drop transition {tr.name}",
            _with_transitions(spec, trs[:k] + trs[k + 1 :]),
        )
    for k, tr in enumerate(trs):
        for target in states:
            if target != tr.target:
                changed = dataclasses.replace(tr, target=target)
                yield Mutant(
                    f"retarget_{tr.name}_{target}",
                    f"transition {tr.name} goes to {target} instead of {tr.target}",
                    _with_transitions(spec, [*trs[:k], changed, *trs[k + 1 :]]),
                )
    for k in range(len(trs) - 1):
        a, b = trs[k], trs[k + 1]
        if set(a.sources) & set(b.sources):  # order matters only where both can fire
            yield Mutant(
                f"swap_{a.name}_{b.name}",
                f"try {b.name} before {a.name}",
                _with_transitions(spec, [*trs[:k], b, a, *trs[k + 2 :]]),
            )
    for k, tr in enumerate(trs):
        for site in range(_compare_sites(tr.when)):
            when, _, change = _flip_site(tr.when, site)
            if change is None:
                continue
            text = ex.unparse(when)
            changed = dataclasses.replace(tr, when=when, when_text=text)
            yield Mutant(
                f"boundary_{tr.name}_{site}",
                f"transition {tr.name}: {change} (when: {text})",
                _with_transitions(spec, [*trs[:k], changed, *trs[k + 1 :]]),
            )
    timer_names = set(spec.timers)
    for p in spec.parameters.values():
        used = [tr for tr in trs if p.name in ex.names(tr.when)]
        if not used:
            continue
        with_timer = any(ex.names(tr.when) & timer_names for tr in used)
        step = spec.period if with_timer else abs(p.value) / 10 or Fraction(1, 10)
        for sign, word in ((1, "up"), (-1, "down")):
            value = p.value + sign * step
            changed_trs = [
                dataclasses.replace(tr, when=_replace_name(tr.when, p.name, value))
                if p.name in ex.names(tr.when)
                else tr
                for tr in trs
            ]
            yield Mutant(
                f"nudge_{p.name}_{word}",
                f"guards read {p.name} as {float(value)} instead of {float(p.value)}",
                _with_transitions(spec, changed_trs),
            )
    for k, tr in enumerate(trs):
        for timer in tr.reset:
            changed = dataclasses.replace(tr, reset=tuple(r for r in tr.reset if r != timer))
            yield Mutant(
                f"keep_{timer}_on_{tr.name}",
                f"transition {tr.name} no longer resets {timer}",
                _with_transitions(spec, [*trs[:k], changed, *trs[k + 1 :]]),
            )


def _verdicts(report: Report) -> dict[str, str]:
    return {r.name: r.status for r in report.results}


def mutation_run(
    spec: Spec,
    baseline: Report | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
    share: bool = True,
) -> MutationRun:
    """Check every mutant; killed when a result that holds on ``spec`` does not hold on it.

    ``progress(done, total)`` is called after each mutant. ``workers`` > 1 judges mutants in
    a process pool; the result is the same (mutants are independent and merged in order).
    Each mutant's graph is laid over the spec's (``share``, see
    :func:`~verify.check.abstraction.patched`): its partitions, configurations, and the
    rule's rows, class groups, edges and property values of every state the mutation leaves
    alone, only what the mutation changes computed and only what a run reaches judged;
    ``share=False`` builds and checks every mutant from scratch (the same run, slower).
    """
    with _few_collections():
        return _run(spec, _verdicts(baseline or check(spec)), progress, workers, share)


@contextmanager
def _few_collections() -> Iterator[None]:
    """The cyclic collector seldom: the mutants' graphs are hundreds of thousands of small
    objects, freed by reference counting, that its frequent passes would scan again and
    again (a third of the run)."""
    before = gc.get_threshold()
    gc.set_threshold(50_000, 20, 100)
    try:
        yield
    finally:
        gc.set_threshold(*before)


def _run(
    spec: Spec,
    base: dict[str, str],
    progress: Callable[[int, int], None] | None,
    workers: int,
    share: bool,
) -> MutationRun:
    original = _Original(spec, share)
    every = list(mutants(spec))
    verdicts: list[tuple[str, str | None]] = []

    def tick() -> None:
        if progress is not None:
            progress(len(verdicts), len(every))

    tick()
    if workers <= 1:
        for m in every:
            verdicts.append(_judge(m, base, original))
            tick()
    else:
        pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=get_context("spawn"),
            initializer=_remember,
            initargs=(base, spec, share),
        )
        with pool:
            for verdict in pool.map(_judge_remembered, every, chunksize=2):
                verdicts.append(verdict)
                tick()
    killed = [m.name for m, (v, _) in zip(every, verdicts, strict=True) if v == "killed"]
    return MutationRun(
        total=len(every),
        killed=tuple(killed),
        survivors=tuple(m for m, (v, _) in zip(every, verdicts, strict=True) if v == "survivor"),
        killed_by={m.name: (b,) for m, (v, b) in zip(every, verdicts, strict=True) if b},
        equivalent=tuple(
            m.name for m, (v, _) in zip(every, verdicts, strict=True) if v == "equivalent"
        ),
    )


class _Original:
    """The spec's abstraction, its behaviour, and (with ``share``) the evaluator whose
    property values the mutants' copied configurations take."""

    def __init__(self, spec: Spec, share: bool) -> None:
        a = abstraction_of(spec)
        self.behaviour = _behaviour(a)
        self.reference = a
        self.a = a if share else None
        self.ev = Evaluator(a) if share else None


def _judge(m: Mutant, base: dict[str, str], original: _Original) -> tuple[str, str | None]:
    """``equivalent``, ``killed`` (with the first result that broke, cheapest first) or
    ``survivor``."""
    try:
        a = abstraction_of(m.spec, like=original.a, patch=True)
        if _equivalent(a, original.behaviour):  # the same graph: no property tells them apart
            return "equivalent", None
        broken = next(
            (
                r.name
                for r in results(m.spec, a, like=original.ev)
                if base.get(r.name) == "holds" and r.status != "holds"
            ),
            None,
        )
        if broken is None and _bisimilar(a, original.reference):
            return "equivalent", None  # it differs only in what the supervisor never shows
    except UnsupportedSpecError:
        return "survivor", None
    return ("killed", broken) if broken is not None else ("survivor", None)


_REMEMBERED: list[Any] = []  # in a pool worker: the spec's verdicts and its abstraction


def _remember(base: dict[str, str], spec: Spec, share: bool) -> None:
    gc.set_threshold(50_000, 20, 100)  # as in the parent (see ``_few_collections``)
    _REMEMBERED[:] = [base, _Original(spec, share)]


def _judge_remembered(m: Mutant) -> tuple[str, str | None]:
    return _judge(m, _REMEMBERED[0], _REMEMBERED[1])


def _equivalent(a: Abstraction, reference: tuple[Any, ...]) -> bool:
    """``_behaviour(a) == reference``, the configurations compared first (cheap, and they
    differ for most mutants). A patched graph is the one it was laid over when it reaches
    every configuration of it and no other, with the same edges where they were computed."""
    if a.patch is not None:
        return _same_as_under(a)
    if a.configs != reference[0]:
        return False
    return _behaviour(a) == reference


def _same_as_under(a: Abstraction) -> bool:
    assert a.patch is not None and a.origin is not None
    like = a.patch.like
    if len(a.configs) != len(like.configs) or not all(a.patch.live):
        return False
    here = _names(a)
    there = _names(like)
    return all(
        _edge_behaviour(a.edges[i], here) == _edge_behaviour(like.edges[i], there)
        for i, j in enumerate(a.origin)
        if j < 0
    )


def _names(a: Abstraction) -> list[str]:
    return [t.name for t in a.sup.spec.transitions]


def _edge_behaviour(edges: list[Any], names: list[str]) -> tuple[Any, ...]:
    return tuple(
        (e.cls, e.target, names[e.transition] if e.transition >= 0 else None, e.outputs)
        for e in edges
    )


def _bisimilar(a: Abstraction, b: Abstraction) -> bool:
    """Whether the initial configurations of ``a`` and ``b`` are bisimilar for what the
    supervisor shows: its state and outputs on every tick, under every input class (timer
    counts are internal). Partition refinement over both graphs at once."""
    if [p.cuts for p in a.inputs] != [p.cuts for p in b.inputs]:
        return False
    labels: dict[Any, int] = {}
    outputs: dict[Any, int] = {}
    parts = [_observable(x, labels, outputs) for x in (a, b)]
    offset = len(a.configs)
    block = np.concatenate([parts[0][0], parts[1][0]])
    out = np.concatenate([parts[0][1], parts[1][1]])
    target = np.concatenate([parts[0][2], parts[1][2] + offset])
    count = int(block.max()) + 1  # labels are numbered densely from 0
    while True:
        signature = np.column_stack([block, out, block[target]])
        ids: dict[bytes, int] = {}  # each distinct row numbered as it first appears
        refined = np.array([ids.setdefault(row.tobytes(), len(ids)) for row in signature])
        if len(ids) == count:
            return bool(refined[0] == refined[offset])
        block, count = refined, len(ids)


def _observable(
    a: Abstraction, labels: dict[Any, int], outputs: dict[Any, int]
) -> tuple[Any, Any, Any]:
    """Per configuration its label (state, remembered outputs), and per configuration and
    input class (the invalid sample last) the outputs and target of its tick."""
    n_classes = len(a.edge_of_class[0])
    label = np.array(
        [labels.setdefault((c.state, c.memory), len(labels)) for c in a.configs], dtype=np.int64
    )
    out = np.zeros((len(a.configs), n_classes), dtype=np.int64)
    target = np.zeros((len(a.configs), n_classes), dtype=np.int64)
    live = a.patch.live if a.patch is not None else None
    for k, (config, edges) in enumerate(zip(a.configs, a.edges, strict=True)):
        if live is not None and not live[k]:  # no run reaches it (its edges may be stale)
            target[k] = k
            continue
        position = a.edge_of_class[config.state]
        out[k] = [outputs.setdefault(edges[j].outputs, len(outputs)) for j in position]
        target[k] = [edges[j].target for j in position]
    return label, out, target


def _behaviour(a: Abstraction) -> tuple[Any, ...]:
    """The abstraction as data independent of transition order: configurations and edges."""
    names = _names(a)
    return (
        list(a.configs),
        tuple(tuple(p.cuts) for p in a.inputs),
        tuple(tuple(t.cuts) for t in a.timers),
        tuple(_edge_behaviour(edges, names) for edges in a.edges),
    )
