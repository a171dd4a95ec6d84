"""The perception error model: how the network reads each true action, tick after tick.

For each true action ``a`` the model is a Markov chain over *pairs* ``(read action, alpha
class)``: ``initial[a][p]`` is the first tick's pair, ``transition[a][q][p]`` the pair after
pair ``q`` when the true action (of the new tick) is ``a``. Conditioning on the previous pair
keeps bursts of misreadings and their confidence. Alpha classes are the spec's own partition of
alpha (the regions ``taskvet check`` uses), given by the double cut points ``alpha_cuts``:
class ``k`` is ``alpha_cuts[k-1] <= alpha < alpha_cuts[k]``, so the product with the
supervisor is exact for what the supervisor sees.

A network reads the next action before its label changes (it anticipates, and the label is
the script's). So that the product keeps this, the last ``ending`` ticks of a segment have rows
of their own: ``ending_transition[a][tau - 1][q][p]`` is the pair after ``q`` on the tick
``tau`` ticks before the end of a segment of ``a`` (``tau`` = 1 is its last tick); the task
model counts those ticks down (:class:`TaskModel`). Without them, a reading of the next action
would be spread over the whole segment, and the model would count the supervisor acting on it
as often as the segment is long.

Probabilities are posterior means under a stated prior: each row's counts plus ``prior``
pseudo-counts spread over the row's true action's marginal pair distribution (an empirical-Bayes
Dirichlet prior; a pair never read for that true action anywhere in the data keeps
probability 0). Intervals come from a bootstrap over users.

The file is JSON with ``"taskvet_error_model": 1`` and is validated against
``error_model.schema.json`` (shipped beside this module); a malformed file is an
:class:`ErrorModelError` naming the field.
"""

from __future__ import annotations

import bisect
import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from automaton.errors import TaskvetError

__all__ = [
    "FORMAT_VERSION",
    "SCHEMA_PATH",
    "ErrorModel",
    "ErrorModelError",
    "Stream",
    "TaskModel",
    "fit_error_model",
    "load_error_model",
    "ticks_to_go",
]

FORMAT_VERSION = 1
SCHEMA_PATH = Path(__file__).with_name("error_model.schema.json")
"""The JSON Schema (draft 2020-12) of an error-model file."""

FloatArray = npt.NDArray[np.float64]


class ErrorModelError(TaskvetError, ValueError):
    """An error-model file is missing, not JSON, or breaks its schema; the message names the
    file and the field."""


@dataclass(frozen=True, slots=True)
class Stream:
    """One held-out recording streamed through the network: per tick, the true action (an
    index into ``actions``), the read action (index) and alpha."""

    user: int
    trial: int
    truth: tuple[int, ...]
    read: tuple[int, ...]
    alpha: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class TaskModel:
    """The surgeon's script as a chain over true actions, with phase-type dwell times.

    A segment of action ``a`` lasts ``phases[a]`` geometric phases of per-tick completion
    probability ``leave[a]`` (an Erlang-like discrete phase-type distribution with the data's
    mean dwell and, as far as whole phases allow, its variance); then the next segment's action
    is drawn from ``next_action[a]``. The last action of the script repeats until the task
    ends.

    With ``ending`` = K > 0 a segment is that phase-type time, then K ticks counted down (the
    ticks in which perception has rows of its own, :class:`ErrorModel`); the phases are fitted
    to the dwell minus K, and ``short[a][tau - 1]`` is the probability that a segment of ``a``
    lasts only ``tau`` <= K ticks (it starts inside the countdown).

    ``arrival[goal]`` is the per-tick probability that the arm, moving towards ``goal``, reaches
    it; ``ack`` and ``answer`` the per-tick probabilities that the surgeon acknowledges ERR and
    answers UI with the true action. With ``waits`` the surgeon does not end an action while
    the supervisor waits for it (its state has a transition on that action), as in the proxy's
    scripted surgeon, who keeps handing the ring over until the arm has taken it: the last
    phase before the countdown does not end. These are assumptions, stated with every result.
    """

    phases: tuple[int, ...]
    leave: tuple[float, ...]
    next_action: tuple[tuple[float, ...], ...]
    arrival: Mapping[str, float]
    ack: float
    answer: float
    source: str = ""
    waits: bool = True
    ending: int = 0
    short: tuple[tuple[float, ...], ...] = ()


@dataclass(frozen=True)
class ErrorModel:
    """A fitted perception error model and task model (see the module docstring)."""

    actions: tuple[str, ...]
    alpha_cuts: tuple[float, ...]
    initial: FloatArray  # (A, P)
    transition: FloatArray  # (A, P, P): [true action of the new tick, previous pair, pair]
    counts: FloatArray  # (A, P, P) raw transition counts
    prior: float
    task: TaskModel
    source: Mapping[str, Any] = field(default_factory=dict)
    intervals: Mapping[str, Any] = field(default_factory=dict)
    ending_transition: FloatArray | None = None  # (A, K, P, P): [action, tau - 1, prev, pair]
    ending_counts: FloatArray | None = None  # (A, K, P, P) raw counts

    @property
    def ending(self) -> int:
        """K: the last ticks of a segment with perception rows of their own (0: none)."""
        return 0 if self.ending_transition is None else int(self.ending_transition.shape[1])

    @property
    def n_classes(self) -> int:
        return len(self.alpha_cuts) + 1

    @property
    def n_pairs(self) -> int:
        return len(self.actions) * self.n_classes

    def pair(self, read: int, alpha_class: int) -> int:
        return read * self.n_classes + alpha_class

    def alpha_class(self, alpha: float) -> int:
        return bisect.bisect_right(self.alpha_cuts, alpha)

    def representative_alpha(self, alpha_class: int) -> float:
        """An alpha inside class ``alpha_class`` (its midpoint, or a cut itself for the point
        classes between two adjacent doubles)."""
        lo = 0.0 if alpha_class == 0 else self.alpha_cuts[alpha_class - 1]
        hi = 1.0 if alpha_class == len(self.alpha_cuts) else self.alpha_cuts[alpha_class]
        if alpha_class == len(self.alpha_cuts):
            return max(lo, min(1.0, (lo + 1.0) / 2 if lo < 1.0 else 1.0))
        mid = (lo + hi) / 2
        return mid if lo <= mid < hi else lo

    def perception_assumption(self) -> str:
        """What the model assumes of the network, in one sentence for every result."""
        memory = "the true action and the previous tick's (read action, alpha class)"
        if self.ending:
            memory = (
                "the true action, the previous tick's (read action, alpha class) and, in the "
                f"last {self.ending} ticks of a segment, how many of them remain"
            )
        return (
            f"perception per tick depends only on {memory}; a Dirichlet prior of "
            f"{self.prior:g} pseudo-count per row spread over the true action's observed pairs"
        )

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "taskvet_error_model": FORMAT_VERSION,
            "actions": list(self.actions),
            "alpha_cuts": list(self.alpha_cuts),
            "prior": self.prior,
            "initial": _rows(self.initial),
            "transition": [_rows(m) for m in self.transition],
            "counts": [[[int(c) for c in row] for row in m] for m in self.counts],
            "task": {
                "phases": list(self.task.phases),
                "leave": list(self.task.leave),
                "next_action": [list(r) for r in self.task.next_action],
                "arrival": dict(self.task.arrival),
                "ack": self.task.ack,
                "answer": self.task.answer,
                "source": self.task.source,
                "waits": self.task.waits,
                **(
                    {"ending": self.task.ending, "short": [list(r) for r in self.task.short]}
                    if self.task.ending
                    else {}
                ),
            },
            "source": dict(self.source),
            "intervals": dict(self.intervals),
        }
        if self.ending_transition is not None and self.ending_counts is not None:
            out["ending_transition"] = [
                [_rows(m) for m in per_tau] for per_tau in self.ending_transition
            ]
            out["ending_counts"] = [
                [[[int(c) for c in row] for row in m] for m in per_tau]
                for per_tau in self.ending_counts
            ]
        return out

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=1, sort_keys=True) + "\n")


def _rows(m: FloatArray) -> list[list[float]]:
    return [[float(x) for x in row] for row in m]


# ---------------------------------------------------------------------------------- loading


def load_error_model(path: str | Path) -> ErrorModel:
    """Read and validate an error-model file; :class:`ErrorModelError` names what is wrong."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ErrorModelError(f"{p}: cannot read the error model: {exc.strerror}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ErrorModelError(f"{p}: not a JSON error model: {exc}") from None
    problems = schema_problems(data)
    if problems:
        raise ErrorModelError(f"{p}: not a valid error model:\n" + "\n".join(problems))
    return _from_json(data, p)


def schema_problems(data: Any) -> list[str]:
    """Every way ``data`` breaks the schema, as ``$.path: message`` lines."""
    import jsonschema

    schema = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    validator = jsonschema.Draft202012Validator(schema)
    out = []
    for err in sorted(validator.iter_errors(data), key=lambda e: [str(x) for x in e.path]):
        where = "$" + "".join(f"[{x}]" if isinstance(x, int) else f".{x}" for x in err.path)
        out.append(f"{where}: {err.message}")
    return out


def _from_json(data: Mapping[str, Any], path: Path) -> ErrorModel:
    actions = tuple(data["actions"])
    cuts = tuple(float(c) for c in data["alpha_cuts"])
    n_pairs = len(actions) * (len(cuts) + 1)
    initial = np.asarray(data["initial"], dtype=np.float64)
    transition = np.asarray(data["transition"], dtype=np.float64)
    counts = np.asarray(data["counts"], dtype=np.float64)
    shapes = {
        "initial": (initial.shape, (len(actions), n_pairs)),
        "transition": (transition.shape, (len(actions), n_pairs, n_pairs)),
        "counts": (counts.shape, (len(actions), n_pairs, n_pairs)),
    }
    ending_transition = ending_counts = None
    if "ending_transition" in data:
        ending_transition = np.asarray(data["ending_transition"], dtype=np.float64)
        ending_counts = np.asarray(data.get("ending_counts", []), dtype=np.float64)
        k = ending_transition.shape[1] if ending_transition.ndim == 4 else -1
        want_ending = (len(actions), k, n_pairs, n_pairs)
        shapes["ending_transition"] = (ending_transition.shape, want_ending)
        shapes["ending_counts"] = (ending_counts.shape, want_ending)
    for name, (got, want) in shapes.items():
        if got != want:
            raise ErrorModelError(
                f"{path}: $.{name} has shape {got}, expected {want} "
                f"({len(actions)} actions x {len(cuts) + 1} alpha classes)"
            )
    if list(cuts) != sorted(cuts):
        raise ErrorModelError(f"{path}: $.alpha_cuts must increase, got {list(cuts)}")
    rows = [("initial", initial), ("transition", transition)]
    if ending_transition is not None:
        rows.append(("ending_transition", ending_transition))
    for name, m in rows:
        sums = m.sum(axis=-1)
        bad = np.argwhere(np.abs(sums - 1.0) > 1e-9)
        if bad.size:
            where = "".join(f"[{int(i)}]" for i in bad[0])
            raise ErrorModelError(
                f"{path}: $.{name}{where} sums to {float(sums[tuple(bad[0])])!r}, not 1"
            )
    task = data["task"]
    ending = int(task.get("ending", 0))
    short = tuple(tuple(float(x) for x in r) for r in task.get("short", []))
    if ending != (0 if ending_transition is None else ending_transition.shape[1]):
        raise ErrorModelError(
            f"{path}: $.task.ending is {ending}, but $.ending_transition has rows for "
            f"{0 if ending_transition is None else ending_transition.shape[1]} ticks"
        )
    if ending and (len(short) != len(actions) or any(len(r) != ending for r in short)):
        raise ErrorModelError(
            f"{path}: $.task.short must have {len(actions)} rows of {ending} probabilities"
        )
    return ErrorModel(
        actions=actions,
        alpha_cuts=cuts,
        initial=initial,
        transition=transition,
        counts=counts,
        prior=float(data["prior"]),
        task=TaskModel(
            phases=tuple(int(x) for x in task["phases"]),
            leave=tuple(float(x) for x in task["leave"]),
            next_action=tuple(tuple(float(x) for x in r) for r in task["next_action"]),
            arrival={str(k): float(v) for k, v in task["arrival"].items()},
            ack=float(task["ack"]),
            answer=float(task["answer"]),
            source=str(task.get("source", "")),
            waits=bool(task.get("waits", True)),
            ending=ending,
            short=short,
        ),
        source=dict(data.get("source", {})),
        intervals=dict(data.get("intervals", {})),
        ending_transition=ending_transition,
        ending_counts=ending_counts,
    )


def file_digest(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# ---------------------------------------------------------------------------------- fitting


def fit_error_model(
    streams: Sequence[Stream],
    *,
    actions: Sequence[str],
    alpha_cuts: Sequence[float],
    task: TaskModel,
    prior: float = 1.0,
    source: Mapping[str, Any] | None = None,
    n_boot: int = 200,
    seed: int = 0,
    ending: int = 0,
) -> ErrorModel:
    """Fit the pair chains from held-out ``streams`` (see the module docstring); with
    ``ending`` = K, the last K ticks of each segment that ends inside its recording go to the
    rows of their tick (the segment a recording stops in has no known end: its ticks are the
    segment's body).

    ``intervals`` gets, per true action, the bootstrap 95 % interval over users of the
    per-tick rate of confident misreadings (read != true, alpha in the top class).
    """
    if not streams:
        raise ErrorModelError("no held-out streams to fit the error model from")
    if prior <= 0:
        raise ErrorModelError(f"the prior must be positive, got {prior!r}")
    if ending < 0 or ending != task.ending:
        raise ErrorModelError(
            f"the ending window ({ending} ticks) must be the task model's ({task.ending})"
        )
    cuts = tuple(float(c) for c in alpha_cuts)
    n_actions, n_classes = len(actions), len(cuts) + 1
    n_pairs = n_actions * n_classes
    init_counts = np.zeros((n_actions, n_pairs))
    counts = np.zeros((n_actions, n_pairs, n_pairs))
    end_counts = np.zeros((n_actions, ending, n_pairs, n_pairs))
    for s in streams:
        pairs = [
            r * n_classes + bisect.bisect_right(cuts, a)
            for r, a in zip(s.read, s.alpha, strict=True)
        ]
        init_counts[s.truth[0], pairs[0]] += 1
        to_go = ticks_to_go(s.truth)
        for k in range(1, len(pairs)):
            tau = to_go[k]
            if 0 < tau <= ending:
                end_counts[s.truth[k], tau - 1, pairs[k - 1], pairs[k]] += 1
            else:
                counts[s.truth[k], pairs[k - 1], pairs[k]] += 1
    # (A, P): pairs read for each true action, over all of its ticks
    marginal = counts.sum(axis=1) + end_counts.sum(axis=(1, 2)) + init_counts
    marginal_p = marginal / np.maximum(marginal.sum(axis=1, keepdims=True), 1e-300)
    transition = _posterior(counts, marginal_p[:, None, :], prior)
    initial = init_counts + prior * marginal_p
    initial /= initial.sum(axis=1, keepdims=True)
    ending_transition = None
    if ending:
        # each countdown tick's prior leans on that tick's own reads where it has any
        tick_marginal = end_counts.sum(axis=2)  # (A, K, P)
        tick_p = np.where(
            tick_marginal.sum(axis=2, keepdims=True) > 0,
            tick_marginal / np.maximum(tick_marginal.sum(axis=2, keepdims=True), 1e-300),
            marginal_p[:, None, :],
        )
        ending_transition = _posterior(end_counts, tick_p[:, :, None, :], prior)
    return ErrorModel(
        actions=tuple(actions),
        alpha_cuts=cuts,
        initial=initial,
        transition=transition,
        counts=counts,
        prior=prior,
        task=task,
        source=dict(source or {}),
        intervals=_bootstrap(streams, n_actions, cuts, n_boot, seed),
        ending_transition=ending_transition,
        ending_counts=end_counts if ending else None,
    )


def _posterior(counts: FloatArray, prior_p: FloatArray, prior: float) -> FloatArray:
    """Each row's counts plus ``prior`` pseudo-counts spread as ``prior_p``, normalised."""
    rows = counts + prior * prior_p
    out: FloatArray = rows / rows.sum(axis=-1, keepdims=True)
    return out


def ticks_to_go(truth: Sequence[int]) -> list[int]:
    """Per tick, how many ticks its segment still lasts, itself included (1 on a segment's
    last tick); 0 in the last segment, whose end the recording does not show."""
    out = [0] * len(truth)
    left = 0
    for k in range(len(truth) - 1, -1, -1):
        if k + 1 < len(truth) and truth[k + 1] != truth[k]:
            left = 1
        elif left:
            left += 1
        out[k] = left
    return out


def _bootstrap(
    streams: Sequence[Stream], n_actions: int, cuts: tuple[float, ...], n_boot: int, seed: int
) -> dict[str, Any]:
    top = len(cuts)
    users = sorted({s.user for s in streams})
    per_user = np.zeros((len(users), n_actions, 2))  # confident misreads, ticks
    for s in streams:
        u = users.index(s.user)
        for t, r, a in zip(s.truth, s.read, s.alpha, strict=True):
            per_user[u, t, 1] += 1
            per_user[u, t, 0] += r != t and bisect.bisect_right(cuts, a) == top
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(users), size=(n_boot, len(users)))
    sums = per_user[draws].sum(axis=1)  # (n_boot, A, 2)
    rates = sums[..., 0] / np.maximum(sums[..., 1], 1)
    lo, hi = np.percentile(rates, [2.5, 97.5], axis=0)
    point = per_user.sum(axis=0)
    return {
        "confident_misread_rate": {
            "point": [float(x) for x in point[:, 0] / np.maximum(point[:, 1], 1)],
            "lo": [float(x) for x in lo],
            "hi": [float(x) for x in hi],
            "bootstrap": {"over": "users", "draws": n_boot, "seed": seed, "users": users},
        }
    }


def fit_task_model(
    truths: Sequence[Sequence[int]],
    n_actions: int,
    *,
    arrival: Mapping[str, float],
    ack: float,
    answer: float,
    max_phases: int = 3,
    source: str = "",
    ending: int = 0,
) -> TaskModel:
    """Segment statistics of the true-action sequences: dwell mean and variance per action
    (phases and leave probability by moments, at most ``max_phases`` phases, of the dwell
    minus the ``ending`` countdown; the share of segments shorter than it), and the
    segment-to-segment transition frequencies."""
    dwell: list[list[int]] = [[] for _ in range(n_actions)]
    follows = np.zeros((n_actions, n_actions))
    for seq in truths:
        run = 1
        for k in range(1, len(seq) + 1):
            if k < len(seq) and seq[k] == seq[k - 1]:
                run += 1
                continue
            dwell[seq[k - 1]].append(run)
            if k < len(seq):
                follows[seq[k - 1], seq[k]] += 1
            run = 1
    phases, leave, short = [], [], []
    for a in range(n_actions):
        all_d = np.asarray(dwell[a] or [ending + 1], dtype=np.float64)
        short.append(tuple(float(np.mean(all_d == tau)) for tau in range(1, ending + 1)))
        d = all_d[all_d > ending] - ending
        if d.size == 0:
            d = np.ones(1)
        mean, var = float(d.mean()), float(d.var())
        k = int(min(max_phases, max(1, round(mean * mean / (mean + var))))) if mean > 0 else 1
        phases.append(k)
        leave.append(min(1.0, k / mean))
    rows = []
    for a in range(n_actions):
        total = follows[a].sum()
        if a == n_actions - 1 or total == 0:
            row = np.zeros(n_actions)
            row[a] = 1.0  # the last action (or one never left) repeats
        else:
            row = follows[a] / total
        rows.append(tuple(float(x) for x in row))
    return TaskModel(
        phases=tuple(phases),
        leave=tuple(leave),
        next_action=tuple(rows),
        arrival=dict(arrival),
        ack=ack,
        answer=answer,
        source=source,
        ending=ending,
        short=tuple(short) if ending else (),
    )
