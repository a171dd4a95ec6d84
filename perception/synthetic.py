"""A deterministic synthetic pick-and-place benchmark (thesis table 5.1, actions A01-A08).

No public dataset can be downloaded, so trials are simulated: the kinematics, in the plane, of
the main surgeon's (MS) and the assistant's (AS) tools with their gripper openings and the ring
position, at 10 fps, for several users who differ in speed, path curvature, tremor, hesitation
and grip time (:mod:`perception.motion`). Hard cases are mixed in: missed grasps and regrasps,
a dropped ring (which repeats actions, or brings them out of the usual order), the ring tracker
losing sight, idle pauses, and label boundaries jittered by up to +-0.3 s as annotators do.

Tutorial
--------
>>> from perception.synthetic import FEATURES, generate_benchmark
>>> trials = generate_benchmark(seed=0, n_users=3, trials_per_user=2)
>>> len(trials), trials[0].features.shape[1] == len(FEATURES)
(6, True)
>>> sorted({t.user for t in trials})
[0, 1, 2]

The same arguments give the same bytes: the generator draws from
``numpy.random.default_rng([seed, user, trial])`` only.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from perception._types import ACTIONS, PerceptionError
from perception.motion import UserStyle, grip, hold, reach, sample_styles

__all__ = ["FEATURES", "Trial", "generate_benchmark", "read_trials", "write_features_jsonl"]

#: Feature names, in column order.
FEATURES: tuple[str, ...] = (
    "ms_x",
    "ms_y",
    "ms_grip",
    "as_x",
    "as_y",
    "as_grip",
    "ring_x",
    "ring_y",
    "ring_visible",
)

_Array = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Trial:
    """One simulated recording.

    Attributes
    ----------
    user, index : int
        Which simulated user, and which of that user's trials.
    features : numpy.ndarray
        ``(T, len(FEATURES))`` float32 kinematics.
    labels : numpy.ndarray
        ``(T,)`` int64 class indices into :data:`perception.ACTIONS` (annotated, jittered).
    fps : float
        Frames per second; frame ``i`` is at ``t = i / fps``.
    events : tuple of str
        The hard cases that occur in this trial (``"missed_grasp"``, ``"drop_ms"``, ...).
    """

    user: int
    index: int
    features: npt.NDArray[np.float32] = field(repr=False)
    labels: npt.NDArray[np.int64] = field(repr=False)
    fps: float = 10.0
    events: tuple[str, ...] = ()

    @property
    def times(self) -> _Array:
        """Frame times in seconds."""
        return np.arange(len(self.labels)) / self.fps


class _Scene:
    """Accumulates frames while the script moves the tools and the ring."""

    def __init__(self, rng: np.random.Generator, style: UserStyle, fps: float) -> None:
        self.rng, self.style, self.fps = rng, style, fps
        self.assist = UserStyle(
            speed=style.speed * 1.2,
            curvature=-0.5 * style.curvature,
            tremor=0.5 * style.tremor,
            hesitation=0.5 * style.hesitation,
            grip_time=0.8 * style.grip_time,
        )
        self.ms = np.array([0.12, 0.85]) + rng.uniform(-0.04, 0.04, 2)
        self.as_ = np.array([0.88, 0.85]) + rng.uniform(-0.04, 0.04, 2)
        self.ring = np.array([rng.uniform(0.15, 0.45), rng.uniform(0.15, 0.45)])
        self.ms_grip, self.as_grip = 1.0, 1.0
        self.holder: str | None = None
        self.rows: list[_Array] = []
        self.labels: list[int] = []

    def emit(
        self,
        action: str,
        ms: _Array | None = None,
        as_: _Array | None = None,
        ms_grip: _Array | None = None,
        as_grip: _Array | None = None,
    ) -> None:
        lengths = [len(a) for a in (ms, as_, ms_grip, as_grip) if a is not None]
        n = max(lengths) if lengths else 1

        def pad(a: _Array | None, last: _Array) -> _Array:
            if a is None:
                return np.repeat(last[None, ...], n, axis=0)
            if len(a) < n:
                a = np.concatenate([a, np.repeat(a[-1:], n - len(a), axis=0)])
            return a

        msp = pad(ms, self.ms)
        asp = pad(as_, self.as_)
        msg = pad(None if ms_grip is None else ms_grip[:, None], np.array([self.ms_grip]))
        asg = pad(None if as_grip is None else as_grip[:, None], np.array([self.as_grip]))
        if ms is None:
            msp = msp + _small_tremor(self.rng, n, self.style.tremor * 0.6)
        if as_ is None:
            asp = asp + _small_tremor(self.rng, n, self.assist.tremor * 0.6)
        k = ACTIONS.index(action)
        for i in range(n):
            if self.holder == "ms":
                self.ring = msp[i] + np.array([0.0, -0.015])
            elif self.holder == "as":
                self.ring = asp[i] + np.array([0.0, -0.015])
            self.rows.append(
                np.array([*msp[i], msg[i, 0], *asp[i], asg[i, 0], *self.ring, 1.0])
            )
            self.labels.append(k)
        self.ms, self.as_ = msp[-1].copy(), asp[-1].copy()
        self.ms_grip, self.as_grip = float(msg[-1, 0]), float(asg[-1, 0])

    def idle(self, action: str, lo: float, hi: float) -> None:
        s = self.rng.uniform(lo, hi)
        self.emit(action, ms=hold(self.ms, s, self.style, self.rng, self.fps))


def _small_tremor(rng: np.random.Generator, n: int, sigma: float) -> _Array:
    return rng.normal(0.0, sigma, size=(n, 2))


def _ms_pick(sc: _Scene, events: list[str]) -> None:
    """A01 + A02: reach the ring and grasp it (maybe missing the first grasp)."""
    st, rng, fps = sc.style, sc.rng, sc.fps
    sc.emit("A01", ms=reach(sc.ms, sc.ring + rng.normal(0, 0.01, 2), st, rng, fps))
    sc.emit("A02", ms=hold(sc.ms, rng.uniform(0.2, 0.5), st, rng, fps))
    if rng.random() < 0.25:
        events.append("missed_grasp")
        sc.emit("A02", ms_grip=grip(1.0, 0.1, st, rng, fps))
        sc.emit("A02", ms_grip=grip(0.1, 1.0, st, rng, fps))
        sc.emit("A02", ms=reach(sc.ms, sc.ring + rng.normal(0, 0.01, 2), st, rng, fps, 2.0))
    sc.emit("A02", ms_grip=grip(1.0, 0.0, st, rng, fps))
    sc.holder = "ms"
    sc.emit("A02", ms=hold(sc.ms, rng.uniform(0.2, 0.6), st, rng, fps))


def _script(sc: _Scene, events: list[str]) -> None:
    st, rng, fps = sc.style, sc.rng, sc.fps
    exchange = np.array([0.5, 0.62]) + rng.uniform(-0.06, 0.06, 2)
    target = np.array([rng.uniform(0.62, 0.9), rng.uniform(0.12, 0.35)])
    _ms_pick(sc, events)
    if rng.random() < 0.3:
        events.append("idle")
        sc.idle("A02", 0.5, 2.0)
    path = reach(sc.ms, exchange, st, rng, fps, 0.8)
    if rng.random() < 0.15:
        events.append("drop_ms")
        cut = int(rng.uniform(0.3, 0.7) * len(path))
        sc.emit("A03", ms=path[:cut])
        sc.holder = None
        sc.ring = sc.ring + np.array([0.0, -0.04])
        sc.emit("A03", ms_grip=grip(0.0, 1.0, st, rng, fps))
        _ms_pick(sc, events)
        path = reach(sc.ms, exchange, st, rng, fps, 0.8)
    sc.emit("A03", ms=path)
    a = sc.assist
    meet = exchange + np.array([0.03, -0.01])
    sc.emit("A04", as_=reach(sc.as_, meet, a, rng, fps))
    sc.emit("A05", as_grip=grip(1.0, 0.0, a, rng, fps))
    sc.holder = "as"
    sc.emit("A05", ms_grip=grip(0.0, 1.0, st, rng, fps))
    retreat = sc.ms + np.array([-0.12, 0.08]) + rng.normal(0, 0.02, 2)
    sc.emit("A05", ms=reach(sc.ms, retreat, st, rng, fps, 1.5))
    if rng.random() < 0.2:
        events.append("idle")
        sc.emit("A05", as_=hold(sc.as_, rng.uniform(0.5, 1.5), a, rng, fps))
    path = reach(sc.as_, target, a, rng, fps, 0.8)
    if rng.random() < 0.15:
        events.append("drop_as")
        cut = int(rng.uniform(0.3, 0.7) * len(path))
        sc.emit("A06", as_=path[:cut])
        sc.holder = None
        sc.ring = sc.ring + np.array([0.0, -0.04])
        sc.emit("A06", as_grip=grip(0.0, 1.0, a, rng, fps))
        sc.emit("A04", as_=reach(sc.as_, sc.ring + np.array([0.0, 0.015]), a, rng, fps, 1.5))
        sc.emit("A05", as_grip=grip(1.0, 0.0, a, rng, fps))
        sc.holder = "as"
        path = reach(sc.as_, target, a, rng, fps, 0.8)
    sc.emit("A06", as_=path)
    sc.emit("A07", as_=hold(sc.as_, rng.uniform(0.1, 0.4), a, rng, fps))
    sc.emit("A07", as_grip=grip(0.0, 1.0, a, rng, fps))
    sc.holder = None
    sc.emit("A07", as_=hold(sc.as_, rng.uniform(0.1, 0.4), a, rng, fps))
    home = np.array([0.88, 0.85]) + rng.uniform(-0.04, 0.04, 2)
    sc.emit("A08", as_=reach(sc.as_, home, a, rng, fps))


def _jitter_labels(labels: npt.NDArray[np.int64], rng: np.random.Generator, frames: int) -> None:
    """Move every label boundary by N(0, frames/2) frames, clipped to +-frames; segments stay
    non-empty."""
    bounds = [i for i in range(1, len(labels)) if labels[i] != labels[i - 1]]
    if not bounds:
        return
    seg_labels = [int(labels[0])] + [int(labels[b]) for b in bounds]
    edges = [0, *bounds, len(labels)]
    new = list(edges)
    for j in range(1, len(edges) - 1):
        lo = new[j - 1] + 1
        hi = edges[j + 1] - 1
        shift = int(np.clip(np.rint(rng.normal(0.0, frames / 2)), -frames, frames))
        new[j] = int(np.clip(edges[j] + shift, lo, hi))
    for j, lab in enumerate(seg_labels):
        labels[new[j] : new[j + 1]] = lab


def _simulate(seed: int, user: int, index: int, style: UserStyle, fps: float) -> Trial:
    rng = np.random.default_rng([seed, user, index])
    sc = _Scene(rng, style, fps)
    events: list[str] = []
    _script(sc, events)
    x = np.stack(sc.rows)
    labels = np.asarray(sc.labels, dtype=np.int64)
    n = len(labels)
    # the ring tracker loses sight: position frozen at the last seen value, visibility 0
    if rng.random() < 0.35:
        events.append("tracker_lost")
        start = int(rng.integers(n // 5, n - n // 5))
        stop = min(n, start + round(rng.uniform(1.0, 3.0) * fps))
        x[start:stop, 6:8] = x[start - 1, 6:8]
        x[start:stop, 8] = 0.0
    # sensor noise
    x[:, [0, 1, 3, 4, 6, 7]] += rng.normal(0.0, 0.003, size=(n, 6))
    x[:, [2, 5]] += rng.normal(0.0, 0.02, size=(n, 2))
    _jitter_labels(labels, rng, round(0.3 * fps))
    return Trial(
        user=user,
        index=index,
        features=x.astype(np.float32),
        labels=labels,
        fps=fps,
        events=tuple(sorted(set(events))),
    )


def generate_benchmark(
    seed: int = 0, n_users: int = 6, trials_per_user: int = 8, fps: float = 10.0
) -> tuple[Trial, ...]:
    """Simulate ``n_users * trials_per_user`` trials, deterministic by ``seed``.

    Parameters
    ----------
    seed : int
        Seed of everything (user styles and trials).
    n_users : int
        Number of simulated users (leave-one-user-out needs at least 3).
    trials_per_user : int
        Recordings per user.
    fps : float
        Frame rate; the thesis data is 10 fps.

    Returns
    -------
    tuple of Trial
        Ordered by user, then trial index.
    """
    styles = sample_styles(n_users, seed)
    return tuple(
        _simulate(seed, u, i, styles[u], fps)
        for u in range(n_users)
        for i in range(trials_per_user)
    )


def write_features_jsonl(trial: Trial, path: str | Path) -> None:
    """Write a trial's frames as JSON Lines ``{"t": s, "features": [...]}`` (the stream input)."""
    lines: Iterable[str] = (
        json.dumps({"t": round(float(t), 6), "features": [float(v) for v in row]})
        for t, row in zip(trial.times, trial.features, strict=True)
    )
    Path(path).write_text("".join(line + "\n" for line in lines), encoding="utf-8")


def read_trials(path: str | Path) -> tuple[Trial, ...]:
    """Read recorded trials from a JSON Lines file, one trial per line.

    Each line is an object with ``user`` (int), ``trial`` (int), ``fps`` (number),
    ``labels`` (action names, one per frame), ``features`` (one list of
    ``len(FEATURES)`` numbers per frame) and optionally ``events`` (names) and any other
    keys (``source`` says where the data came from; unknown keys are ignored). The
    closed-loop episodes of the 2D proxy are written in this form
    (``taskvet episodes``). Trials keep the file's order.

    Raises
    ------
    PerceptionError
        The file is missing, or a line is not such an object (the message names the line
        and the field).
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise PerceptionError(f"{path}: cannot read the trials ({exc.strerror})") from None
    out = []
    for n, line in enumerate(text.splitlines(), start=1):
        if line.strip():
            out.append(_trial_line(line, f"{path}:{n}"))
    if not out:
        raise PerceptionError(f"{path}: no trials (one JSON object per line)")
    return tuple(out)


def _trial_line(line: str, where: str) -> Trial:
    try:
        row = json.loads(line)
    except json.JSONDecodeError as exc:
        raise PerceptionError(f"{where}: not JSON ({exc.msg})") from None
    if not isinstance(row, dict):
        raise PerceptionError(f"{where}: expected a JSON object")
    for key in ("user", "trial"):
        if not isinstance(row.get(key), int) or isinstance(row.get(key), bool):
            raise PerceptionError(f"{where}: field '{key}': expected an integer")
    fps = row.get("fps")
    if not isinstance(fps, int | float) or isinstance(fps, bool) or not fps > 0:
        raise PerceptionError(f"{where}: field 'fps': expected a positive number")
    labels, feats = row.get("labels"), row.get("features")
    if not isinstance(labels, list) or not labels or any(a not in ACTIONS for a in labels):
        raise PerceptionError(
            f"{where}: field 'labels': expected a non-empty list of {', '.join(ACTIONS)}"
        )
    try:
        x = np.asarray(feats, dtype=np.float64)
    except (TypeError, ValueError):
        x = np.empty((0, 0))
    if x.shape != (len(labels), len(FEATURES)) or not np.isfinite(x).all():
        raise PerceptionError(
            f"{where}: field 'features': expected {len(labels)} lists of {len(FEATURES)} "
            f"finite numbers (one per label)"
        )
    events = row.get("events", [])
    return Trial(
        user=row["user"], index=row["trial"], features=x.astype(np.float32),
        labels=np.asarray([ACTIONS.index(a) for a in labels], dtype=np.int64),
        fps=float(fps), events=tuple(str(e) for e in events),
    )
