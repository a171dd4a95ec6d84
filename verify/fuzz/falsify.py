"""Robustness-guided falsification: search the traces whose margins come closest to a violation.

A trace here is a few piecewise-constant *segments*: each has a duration and a value for every
input, all decoded from a point θ of the unit cube (a real from its range, an enum from its
values, a bool from θ > 0.5). The objective is the trace's robustness — the smallest
:attr:`~verify.monitor.Monitor.margin` any monitor had on any tick, i.e. how far a real input
or a timer came from the value that would break a property — and the search is the
cross-entropy method (as in S-TaLiRo's stochastic optimisers): sample a population from a
Gaussian over θ, keep the traces of lowest robustness, refit, repeat; a share of every
population stays uniform so the search keeps exploring. It stops at the first trace that
violates a property.

:func:`random_search` draws the same traces uniformly and is the baseline: the benchmark
(``bench/fuzz_bench.py``) prints how many traces each needs on a seeded bug.

    >>> from automaton import load
    >>> r = random_search(load("specs/pick_and_place.yaml"), budget=300, seed=0)
    >>> r.found, r.traces
    (False, 300)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from automaton import Spec
from automaton.model import BoolDomain, EnumDomain, RealDomain
from verify.fuzz.product import Product

__all__ = ["Falsification", "falsify", "random_search"]


@dataclass(frozen=True, slots=True)
class Falsification:
    """The outcome of a search: whether and after how many traces a property broke."""

    found: bool
    traces: int
    properties: tuple[str, ...] = ()
    samples: tuple[Any, ...] = field(default=(), repr=False)
    robustness: tuple[float, ...] = field(default=(), repr=False)  # best per generation


class _Space:
    """θ in [0, 1]^(segments x (1 + inputs)) -> traces."""

    def __init__(self, spec: Spec, segments: int, length: int) -> None:
        self.spec = spec
        self.segments = segments
        self.length = length
        self.inputs = list(spec.inputs.values())
        self.width = 1 + len(self.inputs)
        self.dim = segments * self.width
        period = float(spec.period)
        self.times = [round(period * (j + 1), 9) for j in range(length)]  # each sample's t

    def arrays(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """Decode ``(n, dim)`` points into input arrays ``(n, length)`` (enum indices)."""
        n = theta.shape[0]
        cube = theta.reshape(n, self.segments, self.width)
        weights = 0.1 + cube[:, :, 0]
        ends = np.cumsum(weights, axis=1) / weights.sum(axis=1, keepdims=True)
        ticks = (np.arange(self.length) + 0.5) / self.length
        seg = (ticks[None, None, :] >= ends[:, :, None]).sum(axis=1)
        seg = np.minimum(seg, self.segments - 1)
        out: dict[str, np.ndarray] = {}
        for k, inp in enumerate(self.inputs):
            u = np.take_along_axis(cube[:, :, k + 1], seg, axis=1)
            d = inp.domain
            if isinstance(d, RealDomain):
                lo = d.min if math.isfinite(d.min) else -1e6
                hi = d.max if math.isfinite(d.max) else 1e6
                out[inp.name] = lo + u * (hi - lo)
            elif isinstance(d, EnumDomain):
                out[inp.name] = np.minimum((u * len(d.values)).astype(np.int64), len(d.values) - 1)
            else:
                assert isinstance(d, BoolDomain)
                out[inp.name] = u > 0.5
        return out

    def samples(self, arrays: dict[str, np.ndarray], row: int) -> list[dict[str, Any]]:
        columns: list[list[Any]] = [self.times]
        for inp in self.inputs:
            column = arrays[inp.name][row].tolist()
            d = inp.domain
            if isinstance(d, EnumDomain):
                values = d.values
                column = [values[v] for v in column]
            columns.append(column)
        keys = ("t", *(inp.name for inp in self.inputs))
        return [dict(zip(keys, tick, strict=True)) for tick in zip(*columns, strict=True)]


class _Judge:
    """Violations of a population through the fuzzer's tables; one property's robustness
    through ``step`` and that property's online monitor."""

    def __init__(self, spec: Spec, space: _Space, product: Product | None) -> None:
        self.space = space
        self.product = product if product is not None else Product(spec)
        self.sup = self.product.sup
        self.monitors = self.product.monitors  # the spec's, built once (each run resets one)
        # A trace's robustness per target, by its input rows' bytes: Newton's probes and
        # clipped draws often decode to a trace already scored (a quarter of them here).
        self._scored: dict[tuple[Any, ...], float] = {}

    def violations(self, arrays: dict[str, np.ndarray]) -> tuple[int, tuple[str, ...]] | None:
        n = next(iter(arrays.values())).shape[0]
        invalid = np.zeros((n, self.space.length), dtype=bool)
        bad, _states, _taken, _fired = self.product.walk(self.product.classes(arrays, invalid))
        hits = np.flatnonzero(bad)
        if not hits.size:
            return None
        row = int(hits[0])
        return row, tuple(self.product.violated(int(bad[row])))

    def robustness(self, samples: Sequence[Any], target: int) -> float:
        return self.monitors[target].lowest_margin(self.sup, samples)

    def scores(self, arrays: dict[str, np.ndarray], target: int) -> np.ndarray:
        """The robustness of every trace of ``arrays`` for monitor ``target``."""
        n = next(iter(arrays.values())).shape[0]
        out = np.empty(n)
        for row in range(n):
            key = (target, *(a[row].tobytes() for a in arrays.values()))
            got = self._scored.get(key)
            if got is None:
                got = self._scored[key] = self.robustness(self.space.samples(arrays, row), target)
            out[row] = got
        return out


def falsify(
    spec: Spec,
    budget: int = 5000,
    seed: int = 0,
    *,
    segments: int = 6,
    length: int = 60,
    population: int = 40,
    elite: int = 5,
    explore: float = 0.2,
    product: Product | None = None,
) -> Falsification:
    """Cross-entropy search over ``budget`` traces at most; stops at the first violation.

    Each generation targets one property in turn (round robin), with a search distribution
    of its own: robustness is compared within a property, never across (a property that is
    tight by construction, such as ``speed <= alpha`` where speed is alpha, would otherwise
    hide every other one at margin 0).

    ``product`` is the spec's :class:`~verify.fuzz.product.Product` where the caller has one
    (building it is most of a short search's cost).
    """
    space = _Space(spec, segments, length)
    judge = _Judge(spec, space, product)
    rng = np.random.default_rng([seed, 0xFA15])
    targets = [j for j, m in enumerate(judge.monitors) if m.measured]
    means = {j: np.full(space.dim, 0.5) for j in targets}
    stds = {j: np.full(space.dim, 0.5) for j in targets}
    used = 0
    generation = 0
    history: list[float] = []
    while used < budget:
        size = min(population, budget - used)
        target = targets[generation % len(targets)] if targets else None
        fresh = rng.random((size, space.dim))
        if target is None or generation < len(targets):
            theta = fresh
        else:
            guided = means[target] + stds[target] * rng.standard_normal((size, space.dim))
            theta = np.where(
                (rng.random(size) < explore)[:, None], fresh, np.clip(guided, 0.0, 1.0)
            )
        arrays = space.arrays(theta)
        found = _found(judge=judge, space=space, arrays=arrays, used=used, history=history)
        if found is not None:
            return found
        used += size
        generation += 1
        if target is None:
            continue
        scores = judge.scores(arrays, target)
        history.append(float(scores.min()))
        order = np.argsort(scores, kind="stable")
        best = theta[order[:elite]]
        means[target] = best.mean(axis=0)
        stds[target] = np.maximum(best.std(axis=0), 1e-9)
        # Local refinement of the best trace: a Newton step on its margin, aimed at the
        # threshold itself and just beyond it (the margin is locally linear in a real input).
        if math.isfinite(scores[order[0]]) and used + space.dim + 4 <= budget:
            candidates, cost = _newton(
                judge=judge,
                space=space,
                point=theta[order[0]],
                score=scores[order[0]],
                target=target,
            )
            used += cost
            if candidates.size:
                found = _found(
                    judge=judge,
                    space=space,
                    arrays=space.arrays(candidates),
                    used=used,
                    history=history,
                )
                if found is not None:
                    return found
                used += candidates.shape[0]
    return Falsification(
        found=False, traces=used, properties=(), samples=(), robustness=tuple(history)
    )


def _found(
    judge: _Judge, space: _Space, arrays: dict[str, np.ndarray], used: int, history: list[float]
) -> Falsification | None:
    """The search's result when a trace of ``arrays`` violates something (the first such
    row, counted after the ``used`` traces before it), else None."""
    hit = judge.violations(arrays)
    if hit is None:
        return None
    row, names = hit
    samples = tuple(space.samples(arrays, row))
    return Falsification(
        found=True,
        traces=used + row + 1,
        properties=names,
        samples=samples,
        robustness=(*history, -math.inf),
    )


_AIMS = (0.0, -1e-12, -1e-9, -1e-6)  # margins to aim at: the threshold, then just past it


def _newton(
    judge: _Judge, space: _Space, point: np.ndarray, score: float, target: int
) -> tuple[np.ndarray, int]:
    """Candidates from a finite-difference Newton step on ``point``'s margin; their cost."""
    h = 1e-6
    probes = np.repeat(point[None, :], space.dim, axis=0)
    probes[np.arange(space.dim), np.arange(space.dim)] += np.where(point < 1 - h, h, -h)
    steps = probes[np.arange(space.dim), np.arange(space.dim)] - point
    arrays = space.arrays(probes)
    values = judge.scores(arrays, target)
    finite = np.isfinite(values)
    grad = np.where(finite, (np.where(finite, values, score) - score) / steps, 0.0)
    norm = float(grad @ grad)
    if norm == 0.0:
        return np.zeros((0, space.dim)), space.dim
    out = [np.clip(point - (score - aim) * grad / norm, 0.0, 1.0) for aim in _AIMS]
    return np.array(out), space.dim


def random_search(
    spec: Spec,
    budget: int = 100_000,
    seed: int = 0,
    *,
    segments: int = 6,
    length: int = 60,
    product: Product | None = None,
) -> Falsification:
    """The baseline: the same traces, drawn uniformly, checked with the fuzzer's tables."""
    space = _Space(spec, segments, length)
    product = product if product is not None else Product(spec)
    rng = np.random.default_rng([seed, 0x5EA7])
    used = 0
    while used < budget:
        size = min(4096, budget - used)
        arrays = space.arrays(rng.random((size, space.dim)))
        invalid = np.zeros((size, length), dtype=bool)
        bad, _states, _taken, _fired = product.walk(product.classes(arrays, invalid))
        hits = np.flatnonzero(bad)
        if hits.size:
            row = int(hits[0])
            names = tuple(product.violated(int(bad[row])))
            return Falsification(True, used + row + 1, names, tuple(space.samples(arrays, row)))
        used += size
    return Falsification(False, used)
