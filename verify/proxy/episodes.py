"""Closed-loop episodes in the proxy: one world for perception's data and for deployment.

A :class:`Surgeon` (a user style of :mod:`perception.motion` and hard cases, all drawn from
seeds) performs the pick-and-place task in the proxy scene while the supervisor and the MPC
drive the assistant, exactly as in deployment (:func:`verify.proxy.replay.run_live`). The
surgeon's script is a phase machine on what physically happens, and its phase is the tick's
true action, the label:

======  ===================================================================================
A01     the surgeon's tool reaches for the ring
A02     it grasps the ring (jaw ramp; a missed grasp closes beside the ring, opens, reaches
        again) and holds it (an idle pause, sometimes)
A03     it carries the ring to the exchange area (sometimes dropping it on the way: A01-A03
        again from where it lies)
A04     it holds the ring still at the exchange until the assistant's tip is at the ring
A05     from the assistant's tip at the ring until the surgeon has let go and retreated
A06     the assistant holds the ring, the surgeon is away, until the tip is at the target
A07     the assistant is at the target until its gripper has opened
A08     the ring is free until the assistant's tip is home; the episode ends one tick later
======  ===================================================================================

Every boundary is an event the scene shows before the supervisor needs the next reading, so
the network that reads these labels never waits for a motion its own reading must cause. The
surgeon answers the console as a surgeon would: ``ack`` after 1 s in ERR, the true action
after 1 s in UI. The ring tracker may lose the ring for a while (``ring_visible`` 0, the
position frozen at the last one seen). Labels are exact (no annotator jitter).

Perception in the loop is either the script itself (the true action with alpha 1.0: the
baseline) or a :class:`perception.Segmenter` reading :func:`verify.proxy.plant.features`.

Per tick an :class:`EpisodeTick` records the time, the label, the features the network reads,
what the supervisor did and a :class:`SceneSnapshot` (both tools' trocar, tip, jaw; the ring,
its holder and visibility; targets and exchange area) from which a camera frame can be drawn.
An :class:`Episode` holds the ticks, the replay's :class:`~verify.proxy.replay.Outcome` and
the trace (``samples``) that :func:`verify.proxy.replay.replay` reproduces.

>>> from automaton import load
>>> ep = run_episode(load("specs/pick_and_place.yaml"), Surgeon.draw(user=0))
>>> ep.delivered, ep.ticks[0].label, ep.ticks[-1].label
(True, 'A01', 'A08')
>>> ep.ticks[0].scene.surgeon.trocar
(-0.05, 0.1)

Same surgeon, same spec, same segmenter: the same episode, tick for tick.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from automaton import Spec
from automaton.analysis import Console, console, reads
from automaton.model import EnumDomain
from perception.motion import UserStyle, grip, hold, reach
from verify.proxy.plant import ReplayConfig, features
from verify.proxy.replay import Outcome, Replay, SurgeonCommand, run_live
from verify.proxy.scene import PickAndPlace

if TYPE_CHECKING:
    from perception import Segmenter

__all__ = [
    "EXPERIMENT",
    "TRAINING",
    "Episode",
    "EpisodeTick",
    "SceneSnapshot",
    "Surgeon",
    "ToolView",
    "dataset_line",
    "read_episodes_summary",
    "run_episode",
    "stall_cut",
    "write_dataset",
]

_AS, _MS = PickAndPlace.AS, PickAndPlace.MS
Point = tuple[float, float]
_Array = np.ndarray[Any, np.dtype[np.float64]]

#: Population of the training surgeons (:meth:`Surgeon.draw`); experiment surgeons are
#: drawn from another, so an experiment never meets a surgeon the network was trained on.
TRAINING = 0
EXPERIMENT = 1


@dataclass(frozen=True, slots=True)
class Surgeon:
    """One simulated surgeon on one trial: a motion style and the trial's hard cases.

    Attributes
    ----------
    user, trial, population
        Who (the style is drawn from ``population`` and ``user``) and which of their trials
        (the hard cases and the motion noise are drawn from all three).
    style
        Motion style in the perception benchmark's unit square (scaled to metres in use).
    missed_grasp, dropped_ring
        The first grasp closes beside the ring; the ring is dropped while carried.
    idle_pause
        Seconds the surgeon holds the grasped ring still before carrying it (0: none).
    tracker_lost
        (start, duration) in seconds of a ring-tracker loss, or None.
    """

    user: int
    trial: int
    population: int
    style: UserStyle
    missed_grasp: bool = False
    dropped_ring: bool = False
    idle_pause: float = 0.0
    tracker_lost: tuple[float, float] | None = None

    @classmethod
    def draw(cls, user: int, trial: int = 0, population: int = TRAINING) -> Surgeon:
        """Draw a surgeon, deterministically: the style over the ranges of
        :func:`perception.motion.sample_styles`, hard cases with the benchmark's rates
        (missed grasp 0.25, dropped ring 0.15, idle pause 0.3, tracker loss 0.35)."""
        rs = np.random.default_rng([population, user, 1])
        style = UserStyle(
            speed=float(rs.uniform(0.14, 0.34)), curvature=float(rs.uniform(-0.3, 0.3)),
            tremor=float(rs.uniform(0.002, 0.012)), hesitation=float(rs.uniform(0.0, 0.6)),
            grip_time=float(rs.uniform(0.4, 1.2)),
        )
        rh = np.random.default_rng([population, user, trial, 2])
        missed, dropped = bool(rh.random() < 0.25), bool(rh.random() < 0.15)
        idle = float(rh.uniform(0.5, 2.0)) if rh.random() < 0.3 else 0.0
        lost = None
        if rh.random() < 0.35:
            lost = (round(float(rh.uniform(2.0, 10.0)), 1), round(float(rh.uniform(1.0, 3.0)), 1))
        return cls(user=user, trial=trial, population=population, style=style,
                   missed_grasp=missed, dropped_ring=dropped, idle_pause=idle,
                   tracker_lost=lost)

    @property
    def events(self) -> tuple[str, ...]:
        """The trial's hard cases by name, sorted."""
        out = [name for name, on in (
            ("dropped_ring", self.dropped_ring), ("idle", self.idle_pause > 0.0),
            ("missed_grasp", self.missed_grasp), ("tracker_lost", self.tracker_lost is not None),
        ) if on]
        return tuple(out)


@dataclass(frozen=True, slots=True)
class ToolView:
    """One tool as a camera sees it: shaft from ``trocar`` to ``tip`` of ``radius`` (m), the
    jaw opening (1 open, 0 closed) and whether its gripper is commanded closed."""

    trocar: Point
    tip: Point
    radius: float
    jaw: float
    closed: bool


@dataclass(frozen=True, slots=True)
class SceneSnapshot:
    """The scene at one tick, in metres (plane coordinates, y up).

    ``ring`` is the ring's true position (``ring_visible`` says whether the tracker sees it),
    ``ring_holder`` ``"assistant"``, ``"surgeon"`` or None; ``targets`` the coloured targets
    (the ring's colour names the right one).
    """

    assistant: ToolView
    surgeon: ToolView
    ring: Point
    ring_radius: float
    ring_colour: str
    ring_holder: str | None
    ring_visible: bool
    targets: tuple[tuple[str, Point], ...]
    target_radius: float
    exchange: Point
    exchange_radius: float


@dataclass(frozen=True, slots=True)
class EpisodeTick:
    """One supervisor tick of an episode.

    ``t`` the tick's time (s); ``label`` the surgeon's true action; ``features`` the frame
    perception reads (:data:`perception.FEATURES` order); ``scene`` the snapshot taken with
    it; ``state`` the supervisor's state after the tick, ``action`` and ``alpha`` its input
    (the network's reading, or the label and 1.0), ``user`` the console input.
    """

    t: float
    tick: int
    label: str
    features: tuple[float, ...]
    scene: SceneSnapshot
    state: str
    action: str
    alpha: float
    user: str


@dataclass(frozen=True, slots=True)
class Episode:
    """A finished episode: the surgeon, the ticks, the replay's outcome and the trace.

    ``misread_transitions`` counts transitions taken on the ``action`` input (those whose
    guard reads it, directly or through a timer) while that input differed from the label;
    ``ui_entries`` the entries into the states that ask the surgeon for the next action (UI),
    ``err_entries`` those into the states that wait for the surgeon's acknowledgement (ERR),
    both found from the spec's guards (:func:`automaton.analysis.console`).
    """

    surgeon: Surgeon
    ticks: tuple[EpisodeTick, ...]
    outcome: Outcome
    samples: tuple[dict[str, Any], ...] = field(repr=False)
    replay: Replay = field(repr=False, compare=False)
    misread_transitions: int = 0
    ui_entries: int = 0
    err_entries: int = 0

    @property
    def delivered(self) -> bool:
        """The ring lies free on the target of its colour."""
        return self.outcome.ring_delivered

    def write_trace(self, path: str | Path) -> None:
        """The episode as a JSON Lines trace that ``taskvet replay`` reproduces."""
        Path(path).write_text(
            "".join(json.dumps(s) + "\n" for s in self.samples), encoding="utf-8"
        )


class _Script:
    """The surgeon's phase machine: a generator advanced once per tick, before perception
    reads the scene; it sets the tick's label and the tip's position at the tick's end."""

    def __init__(self, surgeon: Surgeon, world: PickAndPlace, dt: float) -> None:
        lay = world.layout
        base = surgeon.style
        self.style = UserStyle(
            speed=base.speed * lay.scale, curvature=base.curvature,
            tremor=0.3 * base.tremor * lay.scale, hesitation=base.hesitation,
            grip_time=base.grip_time,
        )
        self.surgeon, self.world, self.dt, self.fps = surgeon, world, dt, 1.0 / dt
        self.rng = np.random.default_rng([surgeon.population, surgeon.user, surgeon.trial, 3])
        self.label = "A01"
        self.next_pos = world.scene.tip(_MS)
        self.grip_cmd: str | None = None
        self._plan = self._script()

    def advance(self) -> bool:
        """One tick of the script; False once it is over."""
        self.grip_cmd = None
        try:
            next(self._plan)
        except StopIteration:
            return False
        return True

    # -------------------------------------------------------------- moves
    def _follow(self, label: str, path: _Array) -> Iterator[None]:
        for p in path[1:]:
            self.label, self.next_pos = label, p
            yield

    def _reach(self, label: str, goal: _Array, factor: float = 1.0) -> Iterator[None]:
        start = self.world.scene.tip(_MS)
        path = reach(start, goal, self.style, self.rng, fps=self.fps, speed_factor=factor)
        yield from self._follow(label, np.concatenate([start[None], path]))

    def _hold(self, label: str, seconds: float) -> Iterator[None]:
        at = self.world.scene.tip(_MS)
        for p in hold(at, seconds, self.style, self.rng, fps=self.fps):
            self.label, self.next_pos = label, p
            yield

    def _wait(self, label: str, done: Callable[[], bool]) -> Iterator[None]:
        at = self.world.scene.tip(_MS)
        while not done():
            for p in hold(at, 1.0, self.style, self.rng, fps=self.fps):
                if done():
                    return
                self.label, self.next_pos = label, p
                yield

    def _grip(self, label: str, closed: bool) -> Iterator[None]:
        at = self.world.scene.tip(_MS)
        start, end = (1.0, 0.0) if closed else (0.0, 1.0)
        ramp = grip(start, end, self.style, self.rng, fps=self.fps)
        for j in ramp[1:-1]:
            self.world.set_jaw(_MS, float(j))
            self.label, self.next_pos = label, at
            yield
        self.world.grip(_MS, closed)
        self.grip_cmd = "closed" if closed else "open"
        self.label, self.next_pos = label, at
        yield

    # -------------------------------------------------------------- the task
    def _pick(self, first: bool) -> Iterator[None]:
        """A01 and A02: reach the ring and grasp it (beside it first, on a missed grasp)."""
        w, lay = self.world, self.world.layout
        if first and self.surgeon.missed_grasp:
            beside = w.grasp_point(_MS) + np.array([-0.003, 0.004])
            yield from self._reach("A01", beside)
            yield from self._hold("A02", float(self.rng.uniform(0.2, 0.5)))
            yield from self._grip("A02", closed=True)
            yield from self._grip("A02", closed=False)
        else:
            yield from self._reach("A01", w.grasp_point(_MS))
            yield from self._hold("A02", float(self.rng.uniform(0.2, 0.5)))
        for _ in range(4):
            if float(np.hypot(*(w.scene.tip(_MS) - w.grasp_point(_MS)))) > 0.5 * lay.grasp_reach:
                yield from self._reach("A02", w.grasp_point(_MS), factor=2.0)
            yield from self._grip("A02", closed=True)
            if w.holder == _MS:
                break
            yield from self._grip("A02", closed=False)
        yield from self._hold("A02", float(self.rng.uniform(0.2, 0.6)))

    def _script(self) -> Iterator[None]:
        w, lay, s = self.world, self.world.layout, self.surgeon
        at_exchange = np.asarray(lay.exchange) - np.array([lay.ring_radius, 0.0])
        yield from self._pick(first=True)
        if s.idle_pause > 0.0:
            yield from self._hold("A02", s.idle_pause)
        if s.dropped_ring:
            start = w.scene.tip(_MS)
            path = reach(start, at_exchange, self.style, self.rng, fps=self.fps,
                         speed_factor=0.8)
            cut = max(2, int(self.rng.uniform(0.3, 0.7) * len(path)))
            yield from self._follow("A03", np.concatenate([start[None], path[:cut]]))
            yield from self._grip("A03", closed=False)  # the ring falls where it is
            yield from self._pick(first=False)
        yield from self._reach("A03", at_exchange, factor=0.8)
        tol = lay.at_goal_tolerance
        yield from self._wait("A04", lambda: w.goal_distance("ring") <= tol)
        yield from self._wait("A05", lambda: w.holder == _AS)
        yield from self._grip("A05", closed=False)
        yield from self._reach("A05", np.asarray(lay.surgeon_retreat), factor=1.5)
        yield from self._wait("A06", lambda: w.holder != _AS or w.goal_distance("target") <= tol)
        yield from self._wait("A07", lambda: w.holder != _AS)
        yield from self._wait("A08", lambda: w.goal_distance("home") <= tol)
        yield from self._hold("A08", self.dt)


class _Source:
    """The live source of an episode: the script, the console, the tracker, the recording."""

    def __init__(self, surgeon: Surgeon, max_time: float, dt: float, con: Console) -> None:
        self.surgeon, self.max_time, self.dt, self.con = surgeon, max_time, dt, con
        self.script: _Script | None = None
        self.recorded: list[tuple[float, str, tuple[float, ...], SceneSnapshot]] = []
        self._since = ("", 0.0)

    def sample(self, world: PickAndPlace, state: str, t: float) -> dict[str, Any] | None:
        if self.script is None:
            self.script = _Script(self.surgeon, world, self.dt)
        script = self.script
        if t > self.max_time + 1e-9 or not script.advance():
            return None
        lost = self.surgeon.tracker_lost
        visible = lost is None or not (lost[0] <= t < lost[0] + lost[1])
        world.set_ring_visible(visible)
        v = (np.asarray(script.next_pos) - world.scene.tip(_MS)) / self.dt
        command = SurgeonCommand(velocity=(float(v[0]), float(v[1])), jaw=world.jaw[_MS],
                                 grip=script.grip_cmd, ring_visible=visible)
        self.recorded.append((t, script.label, tuple(features(world)), _snapshot(world)))
        return {"t": round(t, 9), "action": script.label, "alpha": 1.0,
                "user": self._console(state, script.label), "_surgeon": command.to_json()}

    def _console(self, state: str, label: str) -> str:
        """The surgeon's console: the acknowledgement after 1 s in a state that waits for one
        (ERR), the true action after 1 s in a state that asks for it (UI)."""
        name, ticks = self._since
        ticks = ticks + 1 if name == state else 1
        self._since = (state, ticks)
        if ticks * self.dt >= 1.0 - 1e-9:
            self._since = (state, 0)
            if state in self.con.acks:
                return self.con.acks[state]
            if state in self.con.asks:
                return label
        return self.con.idle


def _snapshot(world: PickAndPlace) -> SceneSnapshot:
    lay = world.layout

    def tool(who: str, trocar: Point, radius: float) -> ToolView:
        x, y = world.scene.tip_xy(who)
        return ToolView(trocar=trocar, tip=(float(x), float(y)), radius=radius,
                        jaw=world.jaw[who], closed=world.gripper_closed[who])

    return SceneSnapshot(
        assistant=tool(_AS, lay.assist_trocar, lay.tool_radius),
        surgeon=tool(_MS, lay.surgeon_trocar, lay.surgeon_radius),
        ring=(float(world.ring[0]), float(world.ring[1])), ring_radius=lay.ring_radius,
        ring_colour=lay.ring_colour, ring_holder=world.holder,
        ring_visible=world.ring_visible, targets=lay.targets, target_radius=lay.target_radius,
        exchange=lay.exchange, exchange_radius=lay.exchange_radius,
    )


def run_episode(
    spec: Spec, surgeon: Surgeon, *, segmenter: Segmenter | None = None,
    config: ReplayConfig | None = None, max_time: float = 60.0,
) -> Episode:
    """Run one episode of ``surgeon`` in the closed loop of ``spec``'s supervisor and the MPC.

    ``segmenter`` (reset first) reads the scene every tick and is the supervisor's
    perception; without one, the script's true action with alpha 1.0 is. The episode ends
    when the surgeon's script is over (the arm home after the ring was released) or at
    ``max_time`` seconds.
    """
    if segmenter is not None:
        segmenter.reset()
    con = _console_of(spec)
    source = _Source(surgeon, max_time, float(spec.period), con)
    result, samples = run_live(spec, source, seed=surgeon.user, config=config,
                               segmenter=segmenter)
    first: dict[int, Any] = {}
    for r in result.records:
        first.setdefault(r.tick, r)
    ticks = tuple(
        EpisodeTick(t=t, tick=n, label=label, features=feats, scene=snap,
                    state=first[n].state, action=first[n].action, alpha=first[n].alpha,
                    user=first[n].user)
        for n, (t, label, feats, snap) in enumerate(source.recorded) if n in first
    )
    on_action = {tr.name for tr in spec.transitions if reads(spec, tr.when, "action")}
    misread, ui, err = _transitions(result, ticks, on_action, con)
    return Episode(surgeon=surgeon, ticks=ticks, outcome=result.outcome,
                   samples=tuple(dict(s) for s in samples), replay=result,
                   misread_transitions=misread, ui_entries=ui, err_entries=err)


def _console_of(spec: Spec) -> Console:
    action = spec.inputs.get("action")
    actions = action.domain.values if action and isinstance(action.domain, EnumDomain) else ()
    return console(spec, "user", actions) or Console(input="user", idle="none",
                                                     acks=MappingProxyType({}), asks=())


def _transitions(result: Replay, ticks: Sequence[EpisodeTick],
                 on_action: set[str], con: Console) -> tuple[int, int, int]:
    """Misread transitions, UI entries and ERR entries of a run, from its ticks."""
    misread = ui = err = 0
    prev = result.outcome.states_visited[0]
    for tk in ticks:
        if tk.state != prev:
            ui += tk.state in con.asks
            err += tk.state in con.acks
            if con.misread_move(prev, tk.state, tk.action, tk.label) and \
                    _by_action(result, prev, tk.state, on_action):
                misread += 1
        prev = tk.state
    return misread, ui, err


def _by_action(result: Replay, source: str, target: str, on_action: set[str]) -> bool:
    return any(tr.name in on_action and source in tr.sources and tr.target == target
               for tr in result.spec.transitions)


def stall_cut(labels: Sequence[str], limit: int) -> int:
    """How many frames to keep: all, or up to ``limit`` frames into the first run of one
    label longer than ``limit`` (a stall repeats one situation; its tail adds nothing but
    weight to one class)."""
    start = 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            if i - start > limit:
                return start + limit
            start = i
    return len(labels)


def dataset_line(episode: Episode, *, source: str, max_stall: float | None = 8.0) -> str:
    """One episode as a line of perception training data (see :func:`write_dataset`),
    cut ``max_stall`` seconds into its first stall (:func:`stall_cut`; None keeps all)."""
    s = episode.surgeon
    labels = [tk.label for tk in episode.ticks]
    fps = 1.0 / _period(episode)
    keep = len(labels) if max_stall is None else stall_cut(labels, round(max_stall * fps))
    return json.dumps({
        "user": s.user, "trial": s.trial, "population": s.population, "source": source,
        "events": list(s.events), "fps": round(fps, 9), "labels": labels[:keep],
        "features": [[round(v, 7) for v in tk.features] for tk in episode.ticks[:keep]],
    }, separators=(",", ":"))


def write_dataset(episodes: Iterable[Episode], path: str | Path, *, source: str) -> int:
    """Write episodes as perception training data (JSON Lines, one trial per line, read by
    :func:`perception.synthetic.read_trials`): user, trial, population, events, fps, the
    labels and the features per tick; ``source`` says where they came from (kept in every
    line). Returns the number of lines."""
    lines = [dataset_line(ep, source=source) for ep in episodes]
    Path(path).write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    return len(lines)


def _period(ep: Episode) -> float:
    return float(ep.replay.spec.period)


def read_episodes_summary(path: str | Path) -> list[dict[str, Any]]:
    """The first line's keys of every trial in a dataset file, without the frames (for a
    quick look: users, trials, events, lengths)."""
    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        row = json.loads(line)
        out.append({k: row[k] for k in ("user", "trial", "population", "source", "events")}
                   | {"ticks": len(row["labels"])})
    return out
