"""The closed-loop experiment: many seeded surgeons, the network in the loop, and the same
surgeons with the script's true actions as perception beside them.

Run ``seed`` is the surgeon ``Surgeon.draw(user=seed, population=EXPERIMENT)`` (a population
the shipped network was not trained on): its style and hard cases come from the seed, so a
run is the same whatever process runs it, and the JSON (:meth:`Experiment.to_json`) is the
same for any number of workers but for ``seconds``.

A run *succeeds* when the ring lies on the target of its colour and every physical safety
condition held. A failed run (network side) is saved as a trace in ``out_dir`` that
``taskvet replay SPEC TRACE --model MODEL`` reproduces.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures import as_completed as done_first
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from automaton import Spec, TaskvetError
from verify.proxy.episodes import EXPERIMENT, Episode, Surgeon, dataset_line, run_episode

__all__ = [
    "THESIS_CONFIDENCE",
    "Experiment",
    "ExperimentError",
    "RunRecord",
    "record_dataset",
    "run_experiment",
]

#: The thesis's Table 5.4: mean alpha of true-positive and false-positive readings online.
THESIS_CONFIDENCE = {"true_positive_mean": 0.67, "false_positive_mean": 0.56}


class ExperimentError(TaskvetError, ValueError):
    """An experiment that cannot run as asked (the message says why)."""


@dataclass(frozen=True, slots=True)
class RunRecord:
    """One run of one perception (network or script): what the JSON's ``runs`` holds, plus
    the sums behind the confidence table (``tp``: readings equal to the label)."""

    seed: int
    delivered: bool
    safe: bool
    task_time: float
    misread_transitions: int
    ui_entries: int
    err_entries: int
    states_visited: tuple[str, ...]
    min_clearance: float
    min_clearance_between: float
    speed_ratio: float
    events: tuple[str, ...]
    tp_alpha: float
    tp_count: int
    fp_alpha: float
    fp_count: int
    agreement: float
    trace: str | None = None

    @property
    def success(self) -> bool:
        """Delivered on the right target, and safe."""
        return self.delivered and self.safe

    def to_json(self) -> dict[str, Any]:
        """The run as the JSON contract has it (non-finite numbers are null)."""
        return {
            "seed": self.seed, "delivered": self.delivered, "safe": self.safe,
            "task_time": _num(self.task_time), "misread_transitions": self.misread_transitions,
            "ui_entries": self.ui_entries, "err_entries": self.err_entries,
            "states_visited": list(self.states_visited),
            "min_clearance": _num(self.min_clearance),
            "min_clearance_between": _num(self.min_clearance_between),
            "trace": self.trace, "speed_ratio": _num(self.speed_ratio),
            "events": list(self.events), "agreement": round(self.agreement, 6),
        }


def _num(x: float) -> float | None:
    return round(float(x), 9) if math.isfinite(x) else None


def record(episode: Episode, seed: int, trace: str | None = None) -> RunRecord:
    """Summarise an episode as a run."""
    o = episode.outcome
    tp = [tk.alpha for tk in episode.ticks if tk.action == tk.label]
    fp = [tk.alpha for tk in episode.ticks if tk.action != tk.label]
    return RunRecord(
        seed=seed, delivered=o.ring_delivered, safe=o.safe, task_time=o.task_time,
        misread_transitions=episode.misread_transitions, ui_entries=episode.ui_entries,
        err_entries=episode.err_entries, states_visited=o.states_visited,
        min_clearance=o.min_clearance, min_clearance_between=o.min_clearance_between,
        speed_ratio=o.max_speed_ratio, events=episode.surgeon.events,
        tp_alpha=float(sum(tp)), tp_count=len(tp), fp_alpha=float(sum(fp)), fp_count=len(fp),
        agreement=len(tp) / max(len(episode.ticks), 1), trace=trace,
    )


def wilson(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def _mean_interval(values: Sequence[float], seed: int) -> tuple[float, list[float]]:
    """Mean and a 95 % percentile-bootstrap interval (2000 resamples, seeded)."""
    x = np.asarray(values, dtype=np.float64)
    if len(x) == 0:
        return 0.0, [0.0, 0.0]
    rng = np.random.default_rng([seed, 95])
    means = x[rng.integers(0, len(x), size=(2000, len(x)))].mean(axis=1)
    lo, hi = np.quantile(means, [0.025, 0.975])
    return float(x.mean()), [round(float(lo), 6), round(float(hi), 6)]


def summary(runs: Sequence[RunRecord], seed: int) -> dict[str, Any]:
    """The aggregate of the JSON contract, with 95 % intervals."""
    n = len(runs)
    ok = sum(r.success for r in runs)
    lo, hi = wilson(ok, n)
    times = np.asarray([r.task_time for r in runs], dtype=np.float64)
    misread, misread_ci = _mean_interval([r.misread_transitions for r in runs], seed)
    ui, ui_ci = _mean_interval([r.ui_entries for r in runs], seed)
    err, err_ci = _mean_interval([r.err_entries for r in runs], seed)
    t_mean, t_ci = _mean_interval(times.tolist(), seed)
    tp_n, fp_n = sum(r.tp_count for r in runs), sum(r.fp_count for r in runs)
    return {
        "runs": n,
        "success_rate": round(ok / n, 6) if n else 0.0,
        "success_interval": [round(lo, 6), round(hi, 6)],
        "delivered_runs": sum(r.delivered for r in runs),
        "unsafe_runs": sum(not r.safe for r in runs),
        "misread_transitions_per_run": round(misread, 6),
        "misread_interval": misread_ci,
        "ui_per_run": round(ui, 6),
        "ui_interval": ui_ci,
        "err_per_run": round(err, 6),
        "err_interval": err_ci,
        "task_time": {
            "median": round(float(np.median(times)), 6) if n else None,
            "p90": round(float(np.quantile(times, 0.9)), 6) if n else None,
            "mean": round(t_mean, 6),
            "mean_interval": t_ci,
        },
        "confidence": {
            "true_positive_mean": round(sum(r.tp_alpha for r in runs) / tp_n, 6) if tp_n else None,
            "false_positive_mean": (
                round(sum(r.fp_alpha for r in runs) / fp_n, 6) if fp_n else None
            ),
            "false_positive_share": round(fp_n / max(tp_n + fp_n, 1), 6),
            "thesis": dict(THESIS_CONFIDENCE),
        },
    }


@dataclass(frozen=True, slots=True)
class Experiment:
    """A finished experiment: per seed the network's run and (if asked) the script's."""

    spec: Spec
    model: str
    model_sha256: str
    seed: int
    runs: tuple[RunRecord, ...]
    baseline: tuple[RunRecord, ...] | None
    seconds: float
    lookahead_model: str | None = None
    lookahead_sha256: str | None = None

    def to_json(self) -> dict[str, Any]:
        """The JSON contract (only ``seconds`` depends on the machine); ``lookahead_model`` and
        ``lookahead_sha256`` follow ``model_sha256`` when the MPC had a look-ahead network."""
        out = summary(self.runs, self.seed)
        out["baseline"] = None if self.baseline is None else summary(self.baseline, self.seed)
        ahead = ({} if self.lookahead_model is None else
                 {"lookahead_model": self.lookahead_model,
                  "lookahead_sha256": self.lookahead_sha256})
        return {
            "spec": self.spec.name, "sha256": self.spec.sha256, "model": self.model,
            "model_sha256": self.model_sha256, **ahead, "seed": self.seed,
            "seconds": round(self.seconds, 3), "summary": out,
            "runs": [r.to_json() for r in self.runs],
        }


@dataclass(frozen=True, slots=True)
class _Job:
    spec: Spec
    model: str
    baseline: bool
    out_dir: str | None
    max_time: float
    ahead: str | None = None


_SEGMENTERS: dict[tuple[str, str | None], Any] = {}


def _segmenter(model: str, ahead: str | None = None) -> Any:
    """The process's segmenter of ``model`` (with look-ahead network ``ahead``, if given),
    loaded once per process, one torch thread."""
    if (model, ahead) not in _SEGMENTERS:
        import perception
        from verify.proxy.camera import in_the_loop
        from verify.proxy.lookahead import load_ahead

        _SEGMENTERS[model, ahead] = (in_the_loop(perception.load_segmenter(model))
                                     if ahead is None else load_ahead(model, ahead))
        perception.set_threads(1)
    return _SEGMENTERS[model, ahead]


def _run_seed(job: _Job, seed: int) -> tuple[RunRecord, RunRecord | None]:
    surgeon = Surgeon.draw(user=seed, population=EXPERIMENT)
    ep = run_episode(job.spec, surgeon, segmenter=_segmenter(job.model, job.ahead),
                     max_time=job.max_time)
    trace = None
    if not (ep.delivered and ep.outcome.safe) and job.out_dir is not None:
        path = Path(job.out_dir) / f"run-{seed}.jsonl"
        path.parent.mkdir(parents=True, exist_ok=True)
        ep.write_trace(path)
        trace = str(path)
    base = None
    if job.baseline:
        base = record(run_episode(job.spec, surgeon, max_time=job.max_time), seed)
    return record(ep, seed, trace), base


def _ignore_interrupts() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_experiment(
    spec: Spec, model: str, *, runs: int, seed: int = 0, workers: int = 1,
    dask: str | None = None, out_dir: str | Path | None = None, baseline: bool = True,
    max_time: float = 60.0, progress: Callable[[int, int], None] | None = None,
    lookahead_model: str | None = None,
) -> Experiment:
    """Run seeds ``seed .. seed + runs - 1`` through the closed loop with ``model`` (a saved
    perception network) as perception, and with the script's true actions beside it when
    ``baseline``. ``workers`` > 1 uses a process pool, ``dask`` a Dask scheduler's address;
    the result does not depend on either. ``progress(done, total)`` is called per run.
    ``lookahead_model`` (a network trained on labels ahead) gives the MPC the predicted
    confidence over its horizon (:mod:`verify.proxy.lookahead`)."""
    if runs < 1:
        raise ExperimentError(f"runs {runs}: give at least 1")
    if workers < 1:
        raise ExperimentError(f"workers {workers}: give at least 1")
    if not Path(model).is_file():
        raise ExperimentError(f"{model}: no such model file (a network saved by "
                              f"'taskvet perception train')")
    if lookahead_model is not None:
        if not Path(lookahead_model).is_file():
            raise ExperimentError(f"{lookahead_model}: no such look-ahead model file")
        _segmenter(str(model), str(lookahead_model))  # a bad pair fails here, before any run
    job = _Job(spec=spec, model=str(model), baseline=baseline,
               out_dir=None if out_dir is None else str(out_dir), max_time=max_time,
               ahead=None if lookahead_model is None else str(lookahead_model))
    seeds = list(range(seed, seed + runs))
    t0 = time.perf_counter()
    results: dict[int, tuple[RunRecord, RunRecord | None]] = {}

    def collect(s: int, res: tuple[RunRecord, RunRecord | None]) -> None:
        results[s] = res
        if progress is not None:
            progress(len(results), runs)

    _map(_run_seed, job, seeds, workers=workers, dask=dask, collect=collect)
    ordered = [results[s] for s in seeds]
    base = tuple(b for _, b in ordered if b is not None) if baseline else None
    digest = hashlib.sha256(Path(model).read_bytes()).hexdigest()
    ahead_digest = (None if lookahead_model is None else
                    hashlib.sha256(Path(lookahead_model).read_bytes()).hexdigest())
    return Experiment(spec=spec, model_sha256=digest, model=str(model), seed=seed,
                      runs=tuple(r for r, _ in ordered), baseline=base,
                      seconds=time.perf_counter() - t0,
                      lookahead_model=None if lookahead_model is None else str(lookahead_model),
                      lookahead_sha256=ahead_digest)


def _map(fn: Callable[[Any, int], Any], job: Any, items: list[int], *, workers: int,
         dask: str | None, collect: Callable[[int, Any], None]) -> None:
    """``collect(item, fn(job, item))`` for every item: here, in a process pool, or on Dask."""
    if dask is not None:
        from distributed import Client, as_completed

        with Client(dask) as client:  # type: ignore[no-untyped-call]
            futures = {client.submit(fn, job, s, pure=False): s for s in items}
            for fut in as_completed(list(futures)):  # type: ignore[no-untyped-call]
                collect(futures[fut], fut.result())
        return
    if workers == 1:
        for s in items:
            collect(s, fn(job, s))
        return
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                               initializer=_ignore_interrupts)
    pending: dict[Future[Any], int] = {}
    try:
        pending = {pool.submit(fn, job, s): s for s in items}
        for fut in done_first(pending):
            collect(pending[fut], fut.result())
    except KeyboardInterrupt:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


@dataclass(frozen=True, slots=True)
class _DataJob:
    spec: Spec
    model: str | None
    trials: int
    first_user: int
    first_trial: int
    population: int
    source: str
    max_time: float
    max_stall: float | None


def _data_line(job: _DataJob, k: int) -> str:
    user, trial = divmod(k, job.trials)
    surgeon = Surgeon.draw(user=job.first_user + user, trial=job.first_trial + trial,
                           population=job.population)
    seg = None if job.model is None else _segmenter(job.model)
    ep = run_episode(job.spec, surgeon, segmenter=seg, max_time=job.max_time)
    return dataset_line(ep, source=job.source, max_stall=job.max_stall)


def record_dataset(
    spec: Spec, path: str | Path, *, users: int, trials: int, first_user: int = 0,
    first_trial: int = 0, population: int = 0, model: str | None = None, workers: int = 1,
    dask: str | None = None, max_time: float = 60.0, max_stall: float | None = 8.0,
    progress: Callable[[int, int], None] | None = None,
) -> int:
    """Record ``users`` x ``trials`` closed-loop episodes (users from ``first_user`` on) as
    perception data (one line per trial, users then trials in order, whatever the workers):
    with ``model`` in the loop (the network's own situations, labelled by the script), else
    the script as perception. Each trial is cut ``max_stall`` seconds into its first stall (see
    :func:`verify.proxy.episodes.stall_cut`)."""
    if users < 1 or trials < 1:
        raise ExperimentError(f"users {users}, trials {trials}: give at least 1 of each")
    if model is not None and not Path(model).is_file():
        raise ExperimentError(f"{model}: no such model file")
    users_text = f"users {first_user}..{first_user + users - 1}, " if first_user else ""
    source = (f"closed loop, {'perception ' + str(model) if model else 'script perception'}, "
              f"population {population}, {users_text}"
              f"trials {first_trial}..{first_trial + trials - 1}")
    job = _DataJob(spec=spec, model=None if model is None else str(model), trials=trials,
                   first_user=first_user, first_trial=first_trial, population=population,
                   source=source,
                   max_time=max_time, max_stall=max_stall)
    lines: dict[int, str] = {}

    def collect(k: int, line: str) -> None:
        lines[k] = line
        if progress is not None:
            progress(len(lines), users * trials)

    _map(_data_line, job, list(range(users * trials)), workers=workers, dask=dask,
         collect=collect)
    text = "".join(lines[k] + "\n" for k in range(users * trials))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(text, encoding="utf-8")
    return len(lines)
