"""Exact verdict regions over a box of parameters: cells, one check per distinct abstraction,
cells merged into boxes.

The box is cut cylindrically, one parameter after another (parameters that share no edge in
independent groups), at the edges of :mod:`verify.tune.relations`. Every cell gets the
verdicts of ``taskvet check`` at its representative; a cell whose abstraction was already
checked (same :meth:`~verify.tune.relations.Relations.signature`) reuses those verdicts, so a
spec is checked once per distinct abstraction, not once per cell; the long timer cells of a
duration are decided by folded graphs instead (:mod:`verify.tune.widen`), each family of them
at once. A group's cells are computed once per signature of the groups before it.
Neighbouring cells with the same verdict (and, for the parameters after, the same regions)
merge, so a result that does not read a parameter has one interval for it, the whole box.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

from automaton import Spec, compile
from automaton.analysis import Codegen
from verify.check.checker import Counterexample, Report, check
from verify.tune.axes import Bound, Cell, cells_between, decimal
from verify.tune.box import BoxError
from verify.tune.relations import Relations, ordered, relations, spec_at
from verify.tune.widen import Family, family_of

__all__ = ["Region", "ResultRegions", "Tuning", "tune_regions"]

Box = Mapping[str, tuple[Fraction, Fraction]]


@dataclass(frozen=True)
class _Piece:
    """An interval of one parameter and what holds inside it (a status, or the pieces of the
    next parameter); ``rep`` is the representative kept for counterexamples."""

    lo: Bound
    hi: Bound
    child: str | tuple[_Piece, ...]
    rep: Fraction = field(compare=False)


@dataclass(frozen=True)
class Region:
    """A box of parameter values where a result has one status.

    ``box`` gives each parameter's bounds; ``point`` is a point inside it next to a boundary
    (where ``counterexample`` was taken, for a failing or vacuous result).
    """

    status: str
    box: Mapping[str, tuple[Bound, Bound]]
    point: Mapping[str, Fraction]
    counterexample: dict[str, Any] | None = None

    def contains(self, point: Mapping[str, Fraction]) -> bool:
        return all(
            lo.admits(point[p], point, True) and hi.admits(point[p], point, False)
            for p, (lo, hi) in self.box.items()
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "box": {p: {**lo.to_json(True), **hi.to_json(False)} for p, (lo, hi) in
                    self.box.items()},
            "counterexample": self.counterexample,
        }


@dataclass(frozen=True)
class ResultRegions:
    name: str
    kind: str
    regions: tuple[Region, ...]

    def status_at(self, point: Mapping[str, Fraction]) -> str:
        """The status at ``point``, from the one region that contains it."""
        found = [r.status for r in self.regions if r.contains(point)]
        assert len(found) == 1, f"{self.name}: {len(found)} regions contain {point}"
        return found[0]

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind,
                "regions": [r.to_json() for r in self.regions]}


@dataclass(frozen=True)
class Tuning:
    """Every result's regions over ``box``; ``cells`` cells, ``checked`` distinct abstractions
    checked one by one, ``widened`` cells decided by folded graphs (``folded`` of them built,
    see :mod:`verify.tune.widen`)."""

    spec: Spec
    box: Mapping[str, tuple[Fraction, Fraction]]
    results: tuple[ResultRegions, ...]
    cells: int
    checked: int
    seconds: float = field(compare=False)
    widened: int = 0
    folded: int = 0

    def result(self, name: str) -> ResultRegions:
        return next(r for r in self.results if r.name == name)

    def to_json(self) -> dict[str, Any]:
        fixed = {n: decimal(p.value) for n, p in self.spec.parameters.items()
                 if n not in self.box}
        return {
            "spec": self.spec.file,
            "sha256": self.spec.sha256,
            "box": {p: {"lo": decimal(lo), "hi": decimal(hi)} for p, (lo, hi) in
                    self.box.items()},
            "fixed": fixed,
            "cells": self.cells,
            "checked": self.checked,
            "widened": {"cells": self.widened, "graphs": self.folded},
            "seconds": round(self.seconds, 6),
            "results": [r.to_json() for r in self.results],
        }


def tune_regions(spec: Spec, box: Box, *, checker: Callable[[Spec], Report] = check) -> Tuning:
    """The exact regions of every result of ``taskvet check`` over ``box``; ``checker`` is
    called once per distinct abstraction (``taskvet check`` itself unless a test or a bench
    counts cells without checking them)."""
    if not box:
        raise BoxError("no parameter to tune: give at least one NAME=LO:HI")
    for name, (lo, hi) in box.items():
        if name not in spec.parameters:
            raise BoxError(f"{spec.file} has no parameter {name!r}")
        if lo > hi:
            raise BoxError(f"{name}: the box's LO {decimal(lo)} is above its HI {decimal(hi)}")
    t0 = time.perf_counter()
    tuner = _Tuner(spec, box, checker)
    nodes, cells = tuner.subtree(0, {})
    results = []
    for k, (name, kind) in enumerate(tuner.names):
        regions = [tuner.region(k, leaf_status, path) for leaf_status, path in
                   _flatten(nodes[k], tuner.order, [])]
        regions.sort(key=lambda r: _order_key(r, box))
        results.append(ResultRegions(name, kind, tuple(regions)))
    folded = sum(f.graphs for f in tuner.families.values())
    return Tuning(spec, dict(box), tuple(results), cells, len(tuner.checks),
                  time.perf_counter() - t0, widened=tuner.widened, folded=folded)


def _order_key(region: Region, box: Box) -> tuple[Fraction, ...]:
    return tuple(region.point[p] for p in box)


Path = list[tuple[str, Bound, Bound, Fraction]]


def _flatten(node: tuple[_Piece, ...], order: Sequence[str], path: Path
             ) -> list[tuple[str, Path]]:
    out: list[tuple[str, Path]] = []
    p = order[len(path)]
    for piece in node:
        here = [*path, (p, piece.lo, piece.hi, piece.rep)]
        if isinstance(piece.child, str):
            out.append((piece.child, here))
        else:
            out += _flatten(piece.child, order, here)
    return out


class _Tuner:
    def __init__(self, spec: Spec, box: Box, checker: Callable[[Spec], Report]) -> None:
        self.spec = spec
        self.checker = checker
        self.box = box
        self.rel: Relations = relations(spec, box)
        self.order = ordered(box, self.rel.groups)
        starts, k = set(), 0
        for g in self.rel.groups:
            starts.add(k)
            k += len(g)
        self.group_starts = starts
        self.checks: dict[tuple[Any, ...], tuple[Report, dict[str, Fraction]]] = {}
        self.constraints: dict[tuple[Any, ...], bool] = {}
        self.memo: dict[tuple[Any, ...], tuple[tuple[tuple[_Piece, ...], ...], int]] = {}
        # Durations whose long cells folded graphs decide (only with the real checker: a
        # checker given for counting is called once per distinct abstraction, as before).
        self.families: dict[str, Family] = {}
        if checker is check:
            for p in box:
                family = family_of(self.rel, p)
                if family is not None:
                    self.families[p] = family
        self.widened = 0
        first = self._report({p: lo for p, (lo, _hi) in box.items()})
        self.names = [(r.name, r.kind) for r in first.results]

    def _checked(self, point: Mapping[str, Fraction]) -> tuple[Report, dict[str, Fraction]]:
        """``taskvet check`` at ``point``'s abstraction, and the point it was run at."""
        sig = self.rel.signature(point, abstraction_only=True)
        got = self.checks.get(sig)
        if got is None:
            got = self.checks[sig] = (self.checker(spec_at(self.spec, point)), dict(point))
        return got

    def _report(self, point: Mapping[str, Fraction]) -> Report:
        return self._checked(point)[0]

    def _verdicts(self, point: Mapping[str, Fraction]) -> list[str]:
        """Every result's status at ``point``, in report order: from a check already made
        at its abstraction, from a family's folded graphs, or from a new check."""
        if self.rel.signature(point, abstraction_only=True) not in self.checks:
            for family in self.families.values():
                decided = family.verdicts(point)
                if decided is not None:
                    self.widened += 1
                    return [decided[name] for name, _kind in self.names]
        return [r.status for r in self._report(point).results]

    def _constraints_hold(self, point: Mapping[str, Fraction]) -> bool:
        sig = self.rel.signature(point)
        got = self.constraints.get(sig)
        if got is None:
            gen = Codegen(spec_at(self.spec, point))
            got = all(bool(gen.expr(e).const) for e, _text in self.spec.constraints)
            self.constraints[sig] = got
        return got

    def statuses(self, point: Mapping[str, Fraction]) -> tuple[str, ...]:
        out = []
        for (name, kind), status in zip(self.names, self._verdicts(point), strict=True):
            if name == "parameter_constraints" and kind == "builtin":
                out.append("holds" if self._constraints_hold(point) else "fails")
            else:
                out.append(status)
        return tuple(out)

    def subtree(self, level: int, point: dict[str, Fraction]
                ) -> tuple[tuple[tuple[_Piece, ...], ...], int]:
        if level in self.group_starts and level > 0:
            key = (level, self.rel.signature(point, params=self.order[:level]))
            got = self.memo.get(key)
            if got is None:
                got = self.memo[key] = self._subtree(level, point)
            return got
        return self._subtree(level, point)

    def _subtree(self, level: int, point: dict[str, Fraction]
                 ) -> tuple[tuple[tuple[_Piece, ...], ...], int]:
        p = self.order[level]
        lo, hi = self.box[p]
        cells = cells_between(lo, hi, self.rel.edges[p], point)
        last = level + 1 == len(self.order)
        kids: list[tuple[Cell, Sequence[Any]]] = []
        total = 0
        for cell in cells:
            here = {**point, p: cell.representative}
            if last:
                kids.append((cell, self.statuses(here)))
                total += 1
            else:
                nodes, n = self.subtree(level + 1, here)
                kids.append((cell, nodes))
                total += n
        n_results = len(self.names)
        merged = tuple(_merge([(c, kid[r]) for c, kid in kids]) for r in range(n_results))
        return merged, total

    def region(self, k: int, status: str, path: Path) -> Region:
        box = {p: (lo, hi) for p, lo, hi, _rep in path}
        point = {p: rep for p, _lo, _hi, rep in path}
        cex = None
        if status != "holds":
            report, checked_at = self._checked(point)  # a check of its own if it was folded
            found = report.results[k].counterexample
            if found is not None:
                cex = self._counterexample(found, checked_at, point)
        return Region(status, {p: box[p] for p in self.box}, {p: point[p] for p in self.box},
                      cex)

    def _counterexample(self, cex: Counterexample, checked_at: Mapping[str, Fraction],
                        point: Mapping[str, Fraction]) -> dict[str, Any]:
        """``cex`` (found at ``checked_at``) moved to ``point``: every real value to the same
        class there, replayed by the supervisor at ``point``."""
        moved = []
        for sample in cex.samples:
            new = dict(sample)
            for name in self.rel.real:
                value = sample.get(name)
                if isinstance(value, float):
                    new[name] = self._move(name, value, checked_at, point)
            moved.append(new)
        ticks = compile(spec_at(self.spec, point)).run(moved)
        steps = [
            {"tick": t.tick, "inputs": {k: v for k, v in s.items() if k != "t"},
             "state": t.state, "outputs": t.outputs, "timers": t.timers}
            for s, t in zip(moved, ticks, strict=True)
        ]
        return {"parameters": {p: decimal(v) for p, v in point.items()}, "steps": steps,
                "loop_start": cex.loop_start}

    def _move(self, name: str, value: float, before: Mapping[str, Fraction],
              after: Mapping[str, Fraction]) -> float:
        old, new = self.rel.cuts_at(name, before), self.rel.cuts_at(name, after)
        lo, hi = self.rel.domains[name]
        k = sum(1 for c in old if value >= c)
        start_old = old[k - 1] if k else lo
        start = new[k - 1] if k else lo
        last = math.nextafter(new[k], -math.inf) if k < len(new) else hi
        if value == start_old or start == last:
            return start
        return _short(start, last)


def _short(lo: float, hi: float) -> float:
    """A short decimal strictly inside ``(lo, hi]`` when there is one, else ``hi``."""
    mid = lo / 2 + hi / 2
    for digits in range(0, 18):
        candidate = round(mid, digits)
        if lo < candidate <= hi:
            return candidate
    return hi


def _merge(items: Sequence[tuple[Cell, Any]]) -> tuple[_Piece, ...]:
    """Runs of neighbouring cells with equal children, each one piece; a piece keeps the
    representative (and child) of its cell next to a differing neighbour."""
    runs: list[list[tuple[Cell, Any]]] = []
    for cell, child in items:
        if runs and runs[-1][0][1] == child:
            runs[-1].append((cell, child))
        else:
            runs.append([(cell, child)])
    out = []
    for k, run in enumerate(runs):
        chosen = run[-1] if k + 1 < len(runs) else run[0]
        out.append(_Piece(run[0][0].lo, run[-1][0].hi, chosen[1], chosen[0].representative))
    return tuple(out)

