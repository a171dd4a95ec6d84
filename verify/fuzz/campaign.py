"""Fuzz campaigns: the compiled supervisor and every monitor over many synthetic traces.

    >>> from automaton import load
    >>> c = fuzz(load("specs/pick_and_place.yaml"), budget=2000, seed=1)
    >>> c.traces, c.violations, c.disagreements
    (2000, (), ())

A campaign draws traces in batches of :data:`BATCH` (batch ``b`` from the seed pair
``(seed, b)``, see :mod:`verify.fuzz.tracegen`), and runs each batch three ways that must
agree:

1. the abstraction's prediction — one table lookup per tick, over the product of the
   abstraction and the monitors' memories (:mod:`verify.fuzz.product`), which gives every
   monitor's verdict; the samples' classes come straight from the generator's compiled
   loop (numpy where numba is not installed);
2. :meth:`~automaton.Supervisor.run_batch` on the values (made in numpy) of the first
   :data:`CROSSED` traces of every :data:`CROSS_EVERY`-th batch and of every violating
   trace, whose states must be the same tick for tick;
3. :meth:`~automaton.Supervisor.step` with the online monitors (:mod:`verify.monitor`), on
   the first traces of every :data:`CHECK_EVERY`-th batch and on every trace that violates
   something: same states, same violations.

Any disagreement is reported on its own (it is a bug in taskvet, not in the spec). Each
violated property gets up to :data:`KEPT` traces, each shrunk to a minimal one (first cut
after the violation, then chunks removed, then values simplified), saved as a trace file whose
first sample records the seed, and de-duplicated by the property and the transition taken on
the violating tick. The result is the same for the same seed whatever the number of workers:
batches are drawn and merged in their own order.
"""

from __future__ import annotations

import hashlib
import json
import math
import pickle
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from automaton import BadLine, Spec, compile
from automaton.analysis import component_moves, use_compiled
from verify.fuzz import tracegen as tg
from verify.fuzz.falsify import falsify
from verify.fuzz.monitor import first_violation, step_all
from verify.fuzz.product import Product
from verify.fuzz.strategies import FuzzError

__all__ = ["BATCH", "Campaign", "FoundViolation", "fuzz"]

BATCH = 1000
"""Traces per task (a process or a Dask worker runs one batch at a time)."""

KEPT = 3
"""Violating traces shrunk per property (the earliest found)."""

CHECKED = 1
"""Traces of every :data:`CHECK_EVERY`-th batch also run through ``step`` and the online
monitors (besides every trace that violates something)."""

CHECK_EVERY = 32
"""Batches per ``step`` cross-check: sized so that the cross-checks cost under a tenth of the
batches' time (a trace through ``step`` and every monitor costs about what a whole batch of
a thousand does; ``bench/fuzz_bench.py --only-stages`` prints the share)."""

CROSSED = 64
"""Traces of every :data:`CROSS_EVERY`-th batch also run through ``run_batch``, from their
values made in numpy (besides every violating trace)."""

CROSS_EVERY = 16
"""Batches per ``run_batch`` cross-check: the values of a few traces cost what the classes of
a whole batch do."""

CONFIDENCE = 0.95


@dataclass(frozen=True, slots=True)
class FoundViolation:
    """A property violated by a campaign trace, shrunk and saved."""

    property: str
    trace: str | None  # the saved trace file (None when the campaign had no out_dir)
    seed: int
    batch: int
    row: int
    tick: int  # the violating tick of the shrunk trace (its last)
    transition: str | None  # taken on that tick
    ticks: int  # length of the shrunk trace
    command: str
    samples: tuple[Any, ...] = field(repr=False, compare=False, default=())
    method: str = "random"  # or "falsification" (robustness-guided, batch -1)

    def to_json(self) -> dict[str, Any]:
        return {
            "property": self.property,
            "trace": self.trace,
            "seed": self.seed,
            "batch": self.batch,
            "row": self.row,
            "tick": self.tick,
            "transition": self.transition,
            "ticks": self.ticks,
            "command": self.command,
            "method": self.method,
        }


@dataclass(frozen=True, slots=True)
class Campaign:
    """What a campaign found; :meth:`to_json` is ``taskvet fuzz --json``."""

    spec: Spec
    traces: int
    length: int
    seed: int
    budget: int
    coverage: dict[str, Any]
    violations: tuple[FoundViolation, ...]
    violating_traces: dict[str, int]
    disagreements: tuple[dict[str, Any], ...]
    checked_with_step: int
    seconds: float = field(compare=False)
    interrupted: bool = False
    monitored: tuple[str, ...] = ()
    falsification_traces: int = 0

    @property
    def violation_bound(self) -> dict[str, Any]:
        """Upper bound, at :data:`CONFIDENCE`, on the probability that a trace of this
        generator violates a property none of the ``traces`` clean ones violated."""
        n = self.traces
        p = 1.0 - (1.0 - CONFIDENCE) ** (1.0 / n) if n else 1.0
        return {
            "confidence": CONFIDENCE,
            "probability": round(p, 9),
            "per": "trace of the campaign's generator",
            "properties": [m for m in self.monitored if m not in self.violating_traces],
        }

    def to_json(self) -> dict[str, Any]:
        return {
            "spec": self.spec.file,
            "sha256": self.spec.sha256,
            "seed": self.seed,
            "budget": self.budget,
            "traces": self.traces,
            "ticks_per_trace": self.length,
            "interrupted": self.interrupted,
            "monitored": list(self.monitored),
            "coverage": self.coverage,
            "violations": [v.to_json() for v in self.violations],
            "violating_traces": dict(self.violating_traces),
            "disagreements": list(self.disagreements),
            "checked_with_step": self.checked_with_step,
            "falsification_traces": self.falsification_traces,
            "violation_bound": self.violation_bound,
            "seconds": round(self.seconds, 3),
        }


# ---------------------------------------------------------------------------- one batch


class _Job(NamedTuple):
    """What a worker needs: the spec, pickled once (a mutant has no file of its own)."""

    spec: bytes
    digest: str
    length: int
    seed: int


class _BatchResult(NamedTuple):
    number: int
    n: int
    violating: dict[int, list[int]]  # monitor bit -> the first rows that violate it
    counts: dict[int, int]  # monitor bit -> violating rows
    taken: bytes  # packed bits over (node, class) entries
    state_ticks: list[int]
    transition_ticks: list[int]
    disagreements: list[dict[str, Any]]
    checked: int


_CACHE: dict[Any, tuple[Spec, Product, tg.Plan]] = {}


def _prepared(job: _Job) -> tuple[Spec, Product, tg.Plan]:
    got = _CACHE.get(job.digest)
    if got is None:
        spec = pickle.loads(job.spec)
        product = Product(spec)
        _CACHE.clear()  # one spec per worker at a time
        got = _CACHE[job.digest] = (spec, product, tg.plan(spec, product.a))
    return got


def _draw(job: _Job, index: int, n: int) -> tg.Batch:
    spec, _, plan = _prepared(job)
    return tg.generate(spec=spec, p=plan, n=n, length=job.length, seed=[job.seed, index])


def _run_batch(job: _Job, index: int, n: int) -> _BatchResult:
    spec, product, plan = _prepared(job)
    batch = _draw(job, index, n)
    # the compiled generator gives the classes without the values; numpy makes the values
    cls = batch.classes() if use_compiled() else product.classes(batch.arrays, batch.invalid != 0)
    bad, states, taken, transitions = product.walk(cls)
    sup = product.sup
    violating: dict[int, list[int]] = {}
    counts: dict[int, int] = {}
    for j in range(len(product.monitors) if bad.any() else 0):
        rows = np.flatnonzero((bad >> np.uint64(j)) & np.uint64(1))
        if rows.size:
            counts[j] = int(rows.size)
            violating[j] = rows[:KEPT].tolist()
    reported = {r for v in violating.values() for r in v}
    disagreements = _batch_disagreement(
        product=product, batch=batch, index=index, rows=_crossed(index, n, reported), states=states
    )
    sampled = range(min(CHECKED, n)) if index % CHECK_EVERY == 0 else range(0)
    check_rows = sorted(set(sampled) | reported)
    for row in check_rows:
        found = _step_disagreement(
            spec=spec,
            product=product,
            plan=plan,
            batch=batch,
            row=row,
            predicted=states[row],
            bits=int(bad[row]),
        )
        if found is not None:
            disagreements.append({"kind": "step", "batch": index, "row": row, **found})
    return _BatchResult(
        number=index,
        n=n,
        violating=violating,
        counts=counts,
        taken=np.packbits(taken).tobytes(),
        state_ticks=_state_ticks(states, len(sup.state_names)),
        transition_ticks=transitions.tolist(),
        disagreements=disagreements,
        checked=len(check_rows),
    )


def _state_ticks(states: np.ndarray, n_states: int) -> list[int]:
    """How many ticks of ``states`` were spent in each state. For a few states, one pass
    of comparisons per state beats bincount's pass with its cast to intp (0.07 against
    0.23 ms for 8 states over a batch)."""
    if n_states > 16:
        counts: list[int] = np.bincount(states.reshape(-1), minlength=n_states).tolist()
        return counts
    return [int(np.count_nonzero(states == k)) for k in range(n_states)]


def _crossed(index: int, n: int, reported: set[int]) -> np.ndarray:
    """The rows of batch ``index`` that run_batch runs too: the first :data:`CROSSED` of
    every :data:`CROSS_EVERY`-th batch, and every violating trace whose verdict is reported."""
    first = range(min(CROSSED, n)) if index % CROSS_EVERY == 0 else range(0)
    return np.array(sorted(set(first) | reported), dtype=np.intp)


def _batch_disagreement(
    product: Product, batch: tg.Batch, index: int, rows: np.ndarray, states: np.ndarray
) -> list[dict[str, Any]]:
    """Where run_batch, on the values of ``rows`` (made by numpy, encoded by run_batch
    itself), enters another state than the tables did on the classes of the batch."""
    if not rows.size:
        return []
    sup = product.sup
    v = batch.values(rows)
    batch_states = sup.run_batch(v.arrays, valid=v.invalid == 0)
    differ = np.argwhere(batch_states != states[rows])
    if not differ.size:
        return []
    row, tick = int(rows[differ[0][0]]), int(differ[0][1])
    return [
        {
            "kind": "run_batch",
            "batch": index,
            "row": row,
            "tick": tick,
            "table": sup.state_names[int(states[row, tick])],
            "run_batch": sup.state_names[int(batch_states[differ[0][0], tick])],
            "rows": int(np.unique(differ[:, 0]).size),
        }
    ]


def _step_disagreement(
    spec: Spec,
    product: Product,
    plan: tg.Plan,
    batch: tg.Batch,
    row: int,
    predicted: np.ndarray,
    bits: int,
) -> dict[str, Any] | None:
    """Where ``step`` and the online monitors differ from the tables on one trace."""
    sup = product.sup
    ms = product.monitors
    for m in ms:
        m.reset()
    samples = tg.samples(spec, plan, batch, row)
    kinds = batch.values([row]).invalid[0]
    state = sup.initial()
    seen = 0
    for tick_no, sample in enumerate(samples):
        state, tick = sup.step(state, sample)
        expected = sup.state_names[int(predicted[tick_no])]
        if tick.state != expected:
            return {"tick": tick_no, "table": expected, "step": tick.state, "sample": sample}
        if (tick.invalid is not None) != bool(kinds[tick_no]):
            return {"tick": tick_no, "invalid": tick.invalid, "sample": repr(sample)}
        seen |= step_all(ms, tick, sample)
    if seen != bits:
        return {
            "tick": None,
            "table": product.violated(bits),
            "monitors": product.violated(seen),
        }
    return None


# ---------------------------------------------------------------------------- shrinking


def shrink(spec: Spec, name: str, samples: Sequence[Any]) -> list[Any]:
    """A small trace that still violates property ``name`` on its last tick."""
    first = first_violation(spec, name)
    at = first(samples)
    if at is None:
        raise FuzzError(f"the trace does not violate {name}")
    current = list(samples[: at + 1])
    chunk = max(1, len(current) // 2)
    while chunk >= 1:
        k = 0
        while k < len(current):
            candidate = current[:k] + current[k + chunk :]
            end = first(candidate) if candidate else None
            if end is not None:
                current = candidate[: end + 1]
            else:
                k += chunk
        chunk //= 2
    period = float(spec.period)
    retimed = [
        {**s, "t": round(period * (k + 1), 9)} if isinstance(s, dict) and "t" in s else s
        for k, s in enumerate(current)
    ]
    if first(retimed) == len(retimed) - 1:
        current = retimed
    return _simplify(spec, current, first)


def _simplify(
    spec: Spec, samples: list[Any], first: Callable[[Sequence[Any]], int | None]
) -> list[Any]:
    """Round reals and drop fields that have defaults, where the violation stays."""
    last = len(samples) - 1
    out = list(samples)
    for k, sample in enumerate(out):
        if not isinstance(sample, dict):
            continue
        for name, value in list(sample.items()):
            inp = spec.inputs.get(name)
            if inp is None:
                continue
            options: list[Any] = []
            if inp.default is not None and value == inp.default:
                options.append(_DROP)
            if isinstance(value, float) and math.isfinite(value):
                options += [round(value, 2), round(value, 4)]
            for option in options:
                trial = dict(sample)
                if option is _DROP:
                    del trial[name]
                elif option == value:
                    continue
                else:
                    trial[name] = option
                candidate = [*out[:k], trial, *out[k + 1 :]]
                if first(candidate) == last:
                    out = candidate
                    sample = trial
                    break
    return out


_DROP = object()


# ---------------------------------------------------------------------------- campaign


def _job(spec: Spec, length: int, seed: int) -> _Job:
    data = pickle.dumps(spec)
    return _Job(data, hashlib.sha256(data).hexdigest(), length, seed)


def _batches(budget: int) -> list[tuple[int, int]]:
    return [(b, min(BATCH, budget - b * BATCH)) for b in range(math.ceil(budget / BATCH))]


Progress = Callable[[int, int, int, float], None]  # traces done, violations, nodes covered, %


def fuzz(
    spec: Spec,
    budget: int = 100_000,
    seed: int = 0,
    *,
    workers: int = 1,
    dask: str | None = None,
    length: int = 200,
    out_dir: str | Path | None = None,
    spec_path: str | None = None,
    progress: Progress | None = None,
    falsify_budget: int = 1000,
) -> Campaign:
    """Run ``budget`` traces of ``length`` ticks; see the module docstring.

    Then ``falsify_budget`` more traces of robustness-guided falsification
    (:func:`verify.falsify.falsify`, seeded from ``seed``) search for the violations random
    traces missed; what it finds is shrunk and saved as well (``method: falsification``).

    ``workers`` > 1 runs batches in a process pool; ``dask`` is the address of a Dask
    scheduler to run them on instead. ``out_dir`` receives the shrunk violating traces;
    ``spec_path`` is how commands in the result name the spec, overrides included (default:
    ``spec.file``).
    A KeyboardInterrupt stops the campaign and returns what the finished batches found, with
    ``interrupted`` set.
    """
    if budget < 1:
        raise FuzzError(f"budget must be at least 1 trace, got {budget}")
    if length < 1:
        raise FuzzError(f"length must be at least 1 tick, got {length}")
    t0 = time.perf_counter()
    job = _job(spec, length, seed)
    _, product, plan = _prepared(job)
    done, interrupted = _random_batches(
        job=job, budget=budget, workers=workers, dask=dask, progress=progress
    )
    falsified: dict[str, list[Any]] = {}
    searched = 0
    if falsify_budget > 0 and not interrupted:
        try:
            outcome = falsify(spec, budget=falsify_budget, seed=seed, product=product)
            searched = outcome.traces
            for name in outcome.properties:
                falsified[name] = list(outcome.samples)
        except KeyboardInterrupt:
            interrupted = True
    c = _merge(
        spec=spec,
        product=product,
        plan=plan,
        job=job,
        done=done,
        budget=budget,
        out_dir=out_dir,
        spec_path=spec_path,
        t0=t0,
        interrupted=interrupted,
        falsified=falsified,
    )
    return replace(c, falsification_traces=searched)


def _random_batches(
    job: _Job, budget: int, workers: int, dask: str | None, progress: Progress | None
) -> tuple[list[_BatchResult], bool]:
    """Every batch of the budget, in a pool or here; the results in batch order, and whether
    Ctrl-C stopped them. Only the batches before the first missing one count: the result
    stays a function of the seed and the number of batches, whatever finished out of order."""
    plan_batches = _batches(budget)
    results: dict[int, _BatchResult] = {}
    interrupted = False
    found = 0

    def collect(r: _BatchResult) -> None:
        nonlocal found
        results[r.number] = r
        found += len(r.counts)
        if progress is not None:
            done = sum(x.n for x in results.values())
            progress(done, found, 0, 0.0)

    try:
        if dask is None and workers <= 1:
            for b, n in plan_batches:
                collect(_run_batch(job, b, n))
        else:
            _parallel(
                job=job, plan_batches=plan_batches, workers=workers, dask=dask, collect=collect
            )
    except KeyboardInterrupt:
        interrupted = True
    done: list[_BatchResult] = []
    for b, _n in plan_batches:
        if b not in results:
            break
        done.append(results[b])
    return done, interrupted


def _ignore_interrupts() -> None:
    """Workers leave Ctrl-C to the parent, which stops the campaign cleanly."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _parallel(
    job: _Job,
    plan_batches: list[tuple[int, int]],
    workers: int,
    dask: str | None,
    collect: Callable[[_BatchResult], None],
) -> None:
    if dask is not None:
        from distributed import Client, as_completed

        with Client(dask) as client:  # type: ignore[no-untyped-call]
            futures = [client.submit(_run_batch, job, b, n, pure=False) for b, n in plan_batches]
            try:
                for fut in as_completed(futures):  # type: ignore[no-untyped-call]
                    collect(fut.result())
            except KeyboardInterrupt:
                client.cancel(futures)
                raise
        return
    pool: Executor = ProcessPoolExecutor(
        max_workers=workers, mp_context=get_context("spawn"), initializer=_ignore_interrupts
    )
    pending: list[Future[_BatchResult]] = []
    try:
        pending = [pool.submit(_run_batch, job, b, n) for b, n in plan_batches]
        from concurrent.futures import as_completed as done_first

        for fut in done_first(pending):
            collect(fut.result())
    except KeyboardInterrupt:
        for fut in pending:
            fut.cancel()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _merge(
    spec: Spec,
    product: Product,
    plan: tg.Plan,
    job: _Job,
    done: list[_BatchResult],
    budget: int,
    out_dir: str | Path | None,
    spec_path: str | None,
    t0: float,
    interrupted: bool,
    falsified: dict[str, list[Any]],
) -> Campaign:
    sup = product.sup
    traces = sum(r.n for r in done)
    names = [m.name for m in product.monitors]
    counts: dict[str, int] = {}
    firsts: dict[str, list[tuple[int, int]]] = {}
    for r in done:
        for j, rows in r.violating.items():
            counts[names[j]] = counts.get(names[j], 0) + r.counts[j]
            kept = firsts.setdefault(names[j], [])
            kept.extend((r.number, row) for row in rows[: KEPT - len(kept)])
    entries = product.n_nodes * product.width
    packed = np.zeros((entries + 7) // 8, dtype=np.uint8)  # the bits stay packed until all are in
    state_ticks = np.zeros(len(sup.state_names), dtype=np.int64)
    transition_ticks = np.zeros(product.n_fired, dtype=np.int64)
    for r in done:
        packed |= np.frombuffer(r.taken, dtype=np.uint8)
        state_ticks += r.state_ticks
        transition_ticks += r.transition_ticks
    taken = np.unpackbits(packed)[:entries].astype(bool)
    coverage = _coverage(
        spec=spec,
        product=product,
        taken=taken,
        state_ticks=state_ticks,
        transition_ticks=transition_ticks,
    )
    shown = spec_path or spec.file
    violations = _violations(
        spec=spec,
        plan=plan,
        job=job,
        firsts=firsts,
        falsified=falsified,
        out_dir=out_dir,
        shown=shown,
        budget=budget,
    )
    for name in falsified:
        counts.setdefault(name, 0)  # found by falsification only
    disagreements = tuple(d for r in done for d in r.disagreements)
    return Campaign(
        spec=spec,
        traces=traces,
        length=job.length,
        seed=job.seed,
        budget=budget,
        coverage=coverage,
        violations=violations,
        violating_traces={n: counts[n] for n in names if n in counts},
        disagreements=_jsonable(disagreements),
        checked_with_step=sum(r.checked for r in done),
        seconds=time.perf_counter() - t0,
        interrupted=interrupted,
        monitored=tuple(names),
    )


def _jsonable(items: Iterable[dict[str, Any]]) -> tuple[dict[str, Any], ...]:
    return tuple(json.loads(json.dumps(d, default=repr)) for d in items)


def _coverage(
    spec: Spec,
    product: Product,
    taken: np.ndarray,
    state_ticks: np.ndarray,
    transition_ticks: np.ndarray,
) -> dict[str, Any]:
    sup = product.sup
    entries = np.flatnonzero(taken)
    classes = entries % product.width
    valid = classes[classes < product.n_classes]
    regions: dict[str, dict[str, int]] = {}
    for part, stride in zip(product.a.inputs, product.class_strides, strict=True):
        seen = np.unique((valid // stride) % part.size)
        regions[part.name] = {"covered": int(seen.size), "total": part.size}
    fired = {tr.name: int(transition_ticks[tr.index + 1]) for tr in spec.transitions}
    return {
        "states": {n: int(state_ticks[k]) for k, n in enumerate(sup.state_names)},
        "unvisited_states": [n for k, n in enumerate(sup.state_names) if not state_ticks[k]],
        "transitions": fired,
        "unexercised_transitions": [n for n, c in fired.items() if c == 0],
        "regions": {
            "covered": sum(r["covered"] for r in regions.values()),
            "total": sum(r["total"] for r in regions.values()),
            "inputs": regions,
        },
        "invalid_samples": bool((classes == product.width - 1).any()),
        "abstract_edges": _edge_coverage(product, entries),
        **({"components": _component_coverage(spec, state_ticks, fired)} if spec.components
           else {}),
    }


def _component_coverage(
    spec: Spec, state_ticks: np.ndarray, fired: dict[str, int]
) -> dict[str, Any]:
    """Coverage in the components' terms: ticks in each component's state (``gate.down``)
    and firings of each component's transition (``gate.start_down``), summed over the
    product's states and transitions that contain them."""
    states: dict[str, int] = {c.qualify(loc): 0 for c in spec.components for loc in c.states}
    for k, name in enumerate(spec.state_names):
        for c, loc in zip(spec.components, spec.places[name], strict=False):
            states[c.qualify(loc)] += int(state_ticks[k])
    moves = {c.qualify(u.transition.name): 0 for c in spec.components for u in c.updates}
    by_name = {t.name: t for t in spec.transitions}
    for name, count in fired.items():
        for move in component_moves(by_name[name]):
            if move in moves:
                moves[move] += count
    return {
        "states": states,
        "unvisited_states": [n for n, c in states.items() if not c],
        "transitions": moves,
        "unexercised_transitions": [n for n, c in moves.items() if not c],
    }


def _edge_coverage(product: Product, entries: np.ndarray) -> dict[str, int]:
    """Edges of the abstraction (a configuration's distinct behaviours) that traces took."""
    a = product.a
    offsets = np.cumsum([0] + [len(e) for e in a.edges])
    nodes, classes = entries // product.width, entries % product.width
    edge_of_class = np.stack(a.edge_of_class)
    index = edge_of_class[product.node_state[nodes], classes]
    ids = offsets[product.node_config[nodes]] + index
    return {"covered": int(np.unique(ids).size), "total": int(a.n_edges)}


def _violations(
    spec: Spec,
    plan: tg.Plan,
    job: _Job,
    firsts: dict[str, list[tuple[int, int]]],
    falsified: dict[str, list[Any]],
    out_dir: str | Path | None,
    shown: str,
    budget: int,
) -> tuple[FoundViolation, ...]:
    """Shrink, de-duplicate and save the kept violating traces (batch -1: falsification)."""
    out: list[FoundViolation] = []
    sup = compile(spec)
    folder = Path(out_dir) if out_dir is not None else None
    if folder is not None and (firsts or falsified):
        folder.mkdir(parents=True, exist_ok=True)
    names = list(firsts) + [n for n in falsified if n not in firsts]
    for name in names:
        keys: set[str | None] = set()
        sources: list[tuple[int, int]] = list(firsts.get(name, []))
        if name in falsified:
            sources.append((-1, 0))
        for b, row in sources:
            if b < 0:
                raw = falsified[name]
            else:
                raw = tg.samples(spec, plan, _draw(job, b, min(BATCH, budget - b * BATCH)), row)
            small = shrink(spec, name, raw)
            transition = sup.run(small)[-1].transition
            if transition in keys:
                continue
            keys.add(transition)
            path = None
            if folder is not None:
                file = folder / f"{name}-{len(keys)}.jsonl"
                origin = {"property": name, "seed": job.seed, "batch": b, "row": row}
                if b < 0:
                    origin = {"property": name, "seed": job.seed, "method": "falsification"}
                _write_trace(file, small, origin)
                path = str(file)
            command = (
                f"taskvet monitor {shown} {path}"
                if path
                else f"taskvet fuzz {shown} --budget {budget} --seed {job.seed}"
            )
            out.append(
                FoundViolation(
                    property=name,
                    trace=path,
                    seed=job.seed,
                    batch=b,
                    row=row,
                    tick=len(small) - 1,
                    transition=transition,
                    ticks=len(small),
                    command=command,
                    samples=tuple(small),
                    method="falsification" if b < 0 else "random",
                )
            )
    return tuple(out)


def _write_trace(path: Path, samples: Sequence[Any], origin: dict[str, Any]) -> None:
    lines = []
    for k, s in enumerate(samples):
        if isinstance(s, BadLine):
            lines.append('{"t": ')  # not JSON: the supervisor reads it as an invalid line
            continue
        record = {"_campaign": origin, **s} if k == 0 else s
        lines.append(json.dumps(record))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
