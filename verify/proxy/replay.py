"""Closed-loop replay of a trace in the 2D proxy: supervisor → MPC → pymunk.

A trace gives, per tick of the spec's period, what the surgeon does and what perception reads
(``action``, ``alpha``, ``user``). :func:`replay` runs the compiled supervisor on those inputs
at the spec's period, with ``at_goal`` computed by the proxy (never taken from the trace); the
supervisor's goal, gripper and speed scale drive the real :class:`mpc.MPC` (planar, one arm,
the surgeon's tool as an :class:`mpc.Obstacle` moving at its velocity) at 10 Hz, whose
velocity commands drive the assistant's tool in pymunk at 100 Hz. The surgeon's tool follows a
script of the trace's actions, moving along paths of the perception benchmark's motion model
(:mod:`perception.motion`), seeded by ``seed``.

Realisability: the trace is *realisable* when the loop does what the trace claims tick by tick
— the trace's own ``at_goal`` (where it gives one) equals the proxy's wherever the value
matters (stepping the supervisor with the trace's value would give another configuration or
transition), and the supervisor in the loop enters the same state as on the trace alone. The
first tick where either fails is ``diverged_at``; disagreements that change nothing (a
counterexample's don't-care ``at_goal: false`` while the arm is in fact at its goal) are
only counted, ``at_goal_mismatches``. From there on the replay lets the plant catch up: a
sample that claims ``at_goal`` is held (repeated, with the proxy's ``at_goal``) while the arm
is still moving to its goal, up to ``max_wait`` seconds, so a reviewer still sees what the
intended sequence of actions does physically. After the last sample the replay keeps the
last inputs until the arm comes to rest (at most ``settle`` seconds).

>>> from automaton import load, read_trace
>>> spec = load("specs/pick_and_place.yaml")
>>> r = replay(spec, list(read_trace("specs/traces/nominal.jsonl")), seed=0)
>>> r.outcome.ring_delivered, r.outcome.safe, r.outcome.states_visited
(True, True, ('I', 'GTR', 'G', 'GTT', 'R', 'End'))
>>> r.outcome.realisable, r.outcome.diverged_at  # at the ring 0.2 s after leaving home
(False, 6)
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from automaton import BadLine, Spec, compile
from automaton.model import EnumDomain
from verify.proxy.plant import Plant, ReplayConfig, ReplayError, features, steps_per
from verify.proxy.scene import PickAndPlace

if TYPE_CHECKING:
    from perception import Estimate, Segmenter

__all__ = [
    "LiveSource",
    "Outcome",
    "Replay",
    "ReplayConfig",
    "ReplayError",
    "Step",
    "SurgeonCommand",
    "features",
    "replay",
    "run_live",
    "surgeon_command",
]

_AS, _MS = PickAndPlace.AS, PickAndPlace.MS


class Step(NamedTuple):
    """One control step (``1 / mpc_hz`` s) of a replay."""

    t: float
    tick: int
    line: int
    state: str
    action: str
    alpha: float
    user: str
    at_goal: bool
    held: bool
    goal: str
    gripper: str
    speed: float
    limit: float
    v_cmd: tuple[float, float]
    v_actual: tuple[float, float]
    tip: tuple[float, float]
    surgeon_tip: tuple[float, float]
    waypoint: tuple[float, float]
    goal_pos: tuple[float, float]
    ring: tuple[float, float]
    holder: str
    clearance: float
    clearance_between: float
    mpc_status: str
    surgeon_action: str


@dataclass(frozen=True, slots=True)
class Outcome:
    """What a replay shows (see :func:`replay`).

    Attributes
    ----------
    realisable, diverged_at, divergence
        Whether the loop did what the trace claims, tick by tick; else the first tick (0-based,
        the trace's line minus one) and why.
    ring_delivered, ring_target
        The ring lies free on the target of its colour; the target it lies on (or None).
    min_clearance, min_clearance_between, d_s
        Smallest clearance between the two tools' capsules at the control samples and between
        them (every physics step, sub-sampled), and the safety distance.
    speed_ok, max_speed_ratio
        ``‖v‖ ≤ α·u_max`` held at every control step (commanded and actual velocity), and the
        largest ratio (inf when the arm moved with a limit of 0).
    task_time
        Seconds until the final state was entered at its goal; the replay's length otherwise.
    states_visited
        The supervisor's states in the order first entered, the initial state first.
    safe
        Every physical safety condition held: both clearances ≥ d_s (within
        ``clearance_tolerance``), the speed limit kept, no contact.
    collision, fallbacks, held_ticks, invalid_samples, missed_grasps, at_goal_mismatches
        The capsules touched (pymunk's shape query); MPC fallback steps; ticks a sample was
        held for the plant; invalid samples; gripper closings away from the ring; ticks where
        the trace's ``at_goal`` disagreed with the proxy's without changing anything.
    """

    realisable: bool
    diverged_at: int | None
    divergence: str
    ring_delivered: bool
    min_clearance: float
    min_clearance_between: float
    d_s: float
    speed_ok: bool
    max_speed_ratio: float
    task_time: float
    states_visited: tuple[str, ...]
    safe: bool
    ring_target: str | None = None
    collision: bool = False
    fallbacks: int = 0
    held_ticks: int = 0
    invalid_samples: int = 0
    missed_grasps: int = 0
    at_goal_mismatches: int = 0


def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True, slots=True)
class Replay:
    """A finished replay: the outcome, the per-step records and what drove them."""

    spec: Spec
    outcome: Outcome
    records: tuple[Step, ...]
    config: ReplayConfig
    seed: int
    samples: int
    ticks: int
    timings: Mapping[str, float] = field(compare=False)
    invalid: tuple[tuple[int, str], ...] = ()
    """(trace line, reason) of every invalid sample."""

    @property
    def u_max(self) -> float:
        """The MPC's speed limit at α = 1 (m/s)."""
        return self.config.u_max

    def to_json(self, steps: bool = False) -> dict[str, Any]:
        """Outcome and summary as JSON-able data (no wall-clock fields: deterministic).

        With ``steps`` the per-step records are included too. Non-finite floats are null.
        """
        out = {
            k: (_json_float(v) if isinstance(v, float) else v)
            for k, v in asdict(self.outcome).items()
        }
        out["states_visited"] = list(self.outcome.states_visited)
        last = self.records[-1] if self.records else None
        data: dict[str, Any] = {
            "spec": self.spec.name,
            "seed": self.seed,
            "rates": {
                "supervisor_hz": float(1 / self.spec.period),
                "mpc_hz": self.config.mpc_hz,
                "physics_hz": self.config.physics_hz,
            },
            "outcome": out,
            "summary": {
                "samples": self.samples,
                "ticks": self.ticks,
                "duration": round(len(self.records) / self.config.mpc_hz, 9),
                "u_max": self.config.u_max,
                "final_state": last.state if last else None,
                "ring": list(last.ring) if last else None,
                "ring_holder": (last.holder or None) if last else None,
                "invalid": [{"line": n, "reason": why} for n, why in self.invalid],
            },
        }
        if steps:
            data["steps"] = [
                {k: (_json_float(v) if isinstance(v, float) else v)
                 for k, v in r._asdict().items()}
                for r in self.records
            ]
        return data


# ---------------------------------------------------------------------------------- surgeon
class _Surgeon:
    """The surgeon's tool: a script of the trace's actions on motion-model paths."""

    def __init__(self, world: PickAndPlace, seed: int, dt: float) -> None:
        from perception.motion import UserStyle, reach, sample_styles

        self._reach = reach
        lay = world.layout
        base = sample_styles(6, seed)[seed % 6]
        self.style = UserStyle(
            speed=base.speed * lay.scale, curvature=base.curvature,
            tremor=0.3 * base.tremor * lay.scale, hesitation=base.hesitation,
            grip_time=base.grip_time,
        )
        self.rng = np.random.default_rng([seed, 11])
        self.world, self.dt = world, dt
        self.path: np.ndarray[Any, np.dtype[np.float64]] | None = None
        self.k = 0
        self.goal: np.ndarray[Any, np.dtype[np.float64]] | None = None

    def _go(self, target: np.ndarray[Any, np.dtype[np.float64]]) -> None:
        if self.goal is not None and float(np.hypot(*(target - self.goal))) < 1e-3:
            return
        start = self.world.scene.tip(_MS)
        self.goal = target.copy()
        if float(np.hypot(*(target - start))) < 1e-3:
            self.path = None
            return
        self.path = self._reach(start, target, self.style, self.rng, fps=1.0 / self.dt)
        self.k = 0

    def velocity(
        self, action: str, scripted: Sequence[float] | None = None
    ) -> np.ndarray[Any, np.dtype[np.float64]]:
        """Decide on ``action`` and return the tip velocity for the next ``dt``.

        ``scripted`` (a trace's ``_ms`` annotation) overrides the script: the tool reaches
        for that point.
        """
        w, lay = self.world, self.world.layout
        holding = w.holder == _MS
        if scripted is not None:
            self._go(np.asarray(scripted, dtype=np.float64))
        elif action == "A01" and w.holder is None:
            self._go(w.grasp_point(_MS))
        elif action == "A02" and not holding:
            w.grip(_MS, True)
            if w.holder != _MS:
                w.grip(_MS, False)  # missed: try again on the next tick
        elif action == "A03" and holding:
            self._go(np.asarray(lay.exchange) - np.array([lay.ring_radius, 0.0]))
        elif action in ("A05", "A06", "A07", "A08") and w.holder == _AS:
            w.release_by(_MS)
            self._go(np.asarray(lay.surgeon_retreat, dtype=np.float64))
        if self.path is None or self.k + 1 >= len(self.path):
            self.path = None
            return np.zeros(2)
        self.k += 1
        nxt = self.path[self.k]
        v: np.ndarray[Any, np.dtype[np.float64]] = (nxt - w.scene.tip(_MS)) / self.dt
        return v

    @property
    def idle(self) -> bool:
        return self.path is None


# ---------------------------------------------------------------------------------- replay
def _check_spec(spec: Spec) -> None:
    need = {"goal", "gripper", "speed"}
    missing = sorted(need - set(spec.outputs))
    if missing or "action" not in spec.inputs or "alpha" not in spec.inputs:
        raise ReplayError(
            f"{spec.name}: the proxy replays specs with inputs action and alpha and outputs "
            f"goal, gripper and speed (the pick-and-place task); missing: "
            f"{', '.join(missing) or 'an input action or alpha'}"
        )
    dom = spec.outputs["goal"].domain
    if isinstance(dom, EnumDomain):
        unknown = sorted(set(dom.values) - {"none", "ring", "target", "home"})
        if unknown:
            raise ReplayError(
                f"{spec.name}: output goal has values the proxy has no place for: "
                f"{', '.join(unknown)} (it knows none, ring, target, home)"
            )


class LiveSource(Protocol):
    """Where a live run's samples come from (a scripted surgeon, :mod:`verify.proxy.episodes`).

    Called once per tick, before perception reads the scene: it may act on the world (the
    surgeon's gripper, the ring tracker) and returns the tick's sample, with a ``_surgeon``
    annotation saying exactly what it did (see :func:`surgeon_command`), or None when the run
    is over.
    """

    def sample(self, world: PickAndPlace, state: str, t: float) -> dict[str, Any] | None:
        """The sample of the tick at time ``t``; the supervisor is in ``state``."""


@dataclass(frozen=True, slots=True)
class SurgeonCommand:
    """A recorded surgeon's exact command for one tick (a trace's ``_surgeon`` field):
    the tip velocity over the tick, the jaw opening, a gripper command (or None), and
    whether the ring tracker sees the ring. Applied before perception reads the scene."""

    velocity: tuple[float, float]
    jaw: float
    grip: str | None
    ring_visible: bool

    def to_json(self) -> dict[str, Any]:
        """The trace field's value (floats exact, as JSON keeps them)."""
        return {"v": list(self.velocity), "jaw": self.jaw, "grip": self.grip,
                "ring_visible": self.ring_visible}

    def apply(self, world: PickAndPlace) -> None:
        """Do the tick's gripper command and tracker state (the velocity is the MPC step's)."""
        if self.grip is not None:
            world.grip(_MS, self.grip == "closed")
        world.set_jaw(_MS, self.jaw)
        world.set_ring_visible(self.ring_visible)


def surgeon_command(sample: Mapping[str, Any], line: int) -> SurgeonCommand:
    """The ``_surgeon`` field of a trace sample, checked (a clear error names the line)."""
    value = sample["_surgeon"]

    def num(x: object) -> bool:
        return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)

    ok = (
        isinstance(value, dict) and set(value) == {"v", "jaw", "grip", "ring_visible"}
        and isinstance(value["v"], list) and len(value["v"]) == 2 and all(map(num, value["v"]))
        and num(value["jaw"]) and 0.0 <= value["jaw"] <= 1.0
        and value["grip"] in (None, "open", "closed") and isinstance(value["ring_visible"], bool)
    )
    if not ok:
        raise ReplayError(
            f"trace line {line}: field '_surgeon': expected {{\"v\": [vx, vy] (m/s), \"jaw\": "
            f"0..1, \"grip\": \"open\", \"closed\" or null, \"ring_visible\": true or false}}, "
            f"got {json.dumps(value)}"
        )
    return SurgeonCommand(velocity=(float(value["v"][0]), float(value["v"][1])),
                          jaw=float(value["jaw"]), grip=value["grip"],
                          ring_visible=value["ring_visible"])


@dataclass(slots=True)
class _Tally:
    """What a replay counts as it goes (the mutable side of :class:`Outcome`)."""

    visited: list[str]
    realisable: bool = True
    diverged_at: int | None = None
    divergence: str = ""
    held_ticks: int = 0
    mismatches: int = 0
    wait: float = 0.0
    settle: float = 0.0
    at_rest: float = 0.0
    task_time: float | None = None
    ticks: int = 0


@dataclass(slots=True)
class _Inputs:
    """The supervisor's last valid inputs and the surgeon's drive, as the records show them."""

    action: str = "A01"
    alpha: float = 0.0
    user: str = "none"
    surgeon_action: str = "A01"
    ms_goal: tuple[float, float] | None = None
    command: SurgeonCommand | None = None
    line: int = 0
    last_sample: dict[str, Any] | None = None
    last_line: int = 0


class _Loop:
    """One closed-loop run: supervisor at the spec's period, MPC and physics in between.

    Samples come from a trace (``samples``; the trace's own supervisor run is the reference
    for realisability) or from a :class:`LiveSource` (no reference; the run ends when the
    source says so).
    """

    def __init__(self, spec: Spec, samples: Sequence[Mapping[str, Any] | BadLine], *,
                 seed: int, config: ReplayConfig, segmenter: Segmenter | None,
                 live: LiveSource | None = None) -> None:
        _check_spec(spec)
        if not samples and live is None:
            raise ReplayError("the trace has no samples; give at least one JSON object line")
        cfg = config
        self.period = period = float(spec.period)
        self.per_tick = per_tick = steps_per(period, cfg.physics_hz, "the spec's period")
        per_mpc = steps_per(1.0 / cfg.mpc_hz, cfg.physics_hz, "the MPC's period")
        if per_tick % per_mpc:
            if per_tick > per_mpc:
                raise ReplayError(
                    f"the spec's period ({period} s) must be a multiple of the MPC's "
                    f"({per_mpc / cfg.physics_hz} s), or shorter"
                )
            per_mpc = per_tick  # a faster supervisor: the MPC runs at its rate
            cfg = replace(cfg, mpc_hz=round(cfg.physics_hz / per_tick))
        self.spec, self.cfg, self.seed, self.segmenter, self.live = spec, cfg, seed, segmenter, live
        self.samples: list[Mapping[str, Any] | BadLine] = list(samples)
        self.has_at_goal = "at_goal" in spec.inputs
        self.defaults = {n for n, i in spec.inputs.items() if i.default is not None}
        self.scripted = [
            _ms_annotation(s, n) if isinstance(s, Mapping) and "_ms" in s else None
            for n, s in enumerate(self.samples, start=1)
        ]
        self.commands = [
            surgeon_command(s, n) if isinstance(s, Mapping) and "_surgeon" in s else None
            for n, s in enumerate(self.samples, start=1)
        ]
        self.sup = sup = compile(spec)
        self.expected = None if live is not None else sup.run(self.samples)
        self.final = {n for n, s in spec.states.items() if s.final}
        self.world = PickAndPlace(cfg.layout)
        self.plant = Plant(self.world, cfg, per_mpc)
        self.surgeon = _Surgeon(self.world, seed, self.plant.dt)
        self.timings = {"supervisor": 0.0, "recording": 0.0}
        self.state = sup.initial()
        self.tick_state = sup.state_names[self.state.state]
        self.outputs = _initial_outputs(spec, sup)
        self.records: list[Step] = []
        self.tally = _Tally(visited=[self.tick_state])
        self.inputs = _Inputs()
        self.next = 0  # next sample
        self.at_goal = False
        self.held = False
        self.max_steps = int(
            (len(self.samples) * period + cfg.settle + cfg.max_wait * 4) * cfg.physics_hz
        ) + 1

    # ------------------------------------------------------------------ the run
    def run(self) -> Replay:
        """Run to the end of the samples (and the settling), then summarise."""
        k = 0
        per_mpc = self.plant.per_mpc
        while self.live is not None or k < self.max_steps:
            if k % self.per_tick == 0:
                c0 = time.perf_counter()
                going = self._tick()
                self.timings["supervisor"] += time.perf_counter() - c0
                if not going:
                    break
            if k % per_mpc == 0:
                self._control(k)
                k += per_mpc
        return self._result()

    def _tick(self) -> bool:
        """One supervisor tick; False when the run is over."""
        tally, world = self.tally, self.world
        t_now = (tally.ticks + 1) * self.period
        self.at_goal = world.at_goal(str(self.outputs["goal"]))
        if self.live is not None and self.next == len(self.samples):
            sample = self.live.sample(world, self.tick_state, t_now)
            if sample is None:
                return False
            self.samples.append(sample)
            self.scripted.append(None)
            self.commands.append(surgeon_command(sample, len(self.samples)))
        elif self.next < len(self.samples) and self.inputs.line != self.next + 1:
            command = self.commands[self.next]
            if command is not None:
                command.apply(world)  # once per sample, not again while it is held
        estimate = None
        if self.segmenter is not None:
            observe = getattr(self.segmenter, "observe", None)  # a camera films the scene
            estimate = (observe(world, features(world), t_now) if observe is not None
                        else self.segmenter.update(features(world), t_now))
        if self.next < len(self.samples):
            new_state, tick = self._sample_tick(t_now, estimate)
        else:
            recorded = self.commands[-1] is not None
            last = self.inputs.last_sample
            if recorded or last is None or tally.settle >= self.cfg.settle - 1e-9 or (
                tally.at_rest >= 1.0 - 1e-9 and self.surgeon.idle
            ):
                return False
            kept = {
                key: v for key, v in last.items() if key not in self.defaults or key == "at_goal"
            }
            kept["t"] = t_now
            if self.has_at_goal:
                kept["at_goal"] = self.at_goal
            feed = _perceived(kept, estimate)
            self.held = True
            tally.settle += self.period
            new_state, tick = self.sup.step(self.state, feed)
            self._took(new_state, tick, feed=feed, line=self.inputs.last_line, t_now=t_now)
        return True

    def _sample_tick(self, t_now: float, estimate: Estimate | None) -> tuple[Any, Any]:
        """A tick on the next sample: feed it, check it against the trace, hold or advance."""
        i, tally = self.next, self.tally
        raw, line = self.samples[i], i + 1
        exp = None if self.expected is None else self.expected[i]
        claim: object = None
        if isinstance(raw, BadLine) or (exp is not None and exp.invalid is not None):
            reason = exp.invalid if exp is not None else None
            feed: Mapping[str, Any] | BadLine = BadLine(
                str(reason or getattr(raw, "reason", "invalid"))
            )
        else:
            sample = dict(raw)
            self.inputs.surgeon_action = str(sample.get("action", self.inputs.surgeon_action))
            claim = sample.get("at_goal") if self.has_at_goal else None
            sample["t"] = t_now
            if self.has_at_goal:
                sample["at_goal"] = self.at_goal
            self.inputs.last_sample, self.inputs.last_line = sample, line
            feed = _perceived(sample, estimate)
        self.inputs.line = line
        self.inputs.command = self.commands[i]
        new_state, tick = self.sup.step(self.state, feed)
        material = False
        if isinstance(claim, bool) and claim != self.at_goal and isinstance(feed, dict):
            # does the trace's value change what the supervisor does?
            alt_state, alt_tick = self.sup.step(self.state, {**feed, "at_goal": claim})
            material = alt_state != new_state or alt_tick.transition != tick.transition
            tally.mismatches += 0 if material else 1
            if tally.realisable and material:
                self._diverged(i, line, (
                    f"the trace has at_goal={'true' if claim else 'false'}, the proxy gives "
                    f"{'true' if self.at_goal else 'false'} (the tool is "
                    f"{1000 * self.world.goal_distance(str(self.outputs['goal'])):.1f} mm "
                    f"from its goal '{self.outputs['goal']}'), so the supervisor would enter "
                    f"{alt_tick.state}, not {tick.state}"
                ))
        if tally.realisable and exp is not None and tick.state != exp.state:
            self._diverged(i, line, (
                f"in the loop the supervisor enters {tick.state}, on the trace alone "
                f"{exp.state} (the proxy's at_goal is {'true' if self.at_goal else 'false'})"
            ))
        self.held = (material and claim is True and float(self.outputs["speed"]) > 0.0
                     and tally.wait < self.cfg.max_wait)
        if self.held:
            tally.wait += self.period
            tally.held_ticks += 1
        else:
            tally.wait = 0.0
            self.next += 1
        self._took(new_state, tick, feed=feed, line=line, t_now=t_now)
        return new_state, tick

    def _diverged(self, i: int, line: int, why: str) -> None:
        self.tally.realisable, self.tally.diverged_at = False, i
        self.tally.divergence = f"tick {i} (trace line {line}): {why}"

    def _took(self, new_state: Any, tick: Any, *, feed: Mapping[str, Any] | BadLine,
              line: int, t_now: float) -> None:
        """Enter the tick's state: outputs, visits, the inputs the records show, the gripper."""
        tally, inputs = self.tally, self.inputs
        self.state = new_state
        tally.ticks += 1
        self.tick_state = tick.state
        self.outputs = tick.outputs
        if self.tick_state not in tally.visited:
            tally.visited.append(self.tick_state)
        if isinstance(feed, dict) and tick.invalid is None:
            inputs.ms_goal = self.scripted[line - 1] or inputs.ms_goal
            inputs.action = str(feed.get("action", inputs.action))
            inputs.alpha = float(feed.get("alpha", inputs.alpha))
            inputs.user = str(feed.get("user", "none"))
        self.world.grip(_AS, self.outputs["gripper"] == "closed")
        if (tally.task_time is None and self.tick_state in self.final
                and self.world.at_goal(str(self.outputs["goal"]))):
            tally.task_time = t_now - self.period

    def _control(self, k: int) -> None:
        """One MPC step and the physics under it; one record."""
        inputs, plant = self.inputs, self.plant
        goal, speed = str(self.outputs["goal"]), float(self.outputs["speed"])
        if inputs.command is not None:
            v_ms = np.asarray(inputs.command.velocity, dtype=np.float64)
        else:
            v_ms = self.surgeon.velocity(inputs.surgeon_action, inputs.ms_goal)
        ahead = getattr(self.segmenter, "speed_ahead", None)  # a look-ahead network
        c = plant.step(goal, speed, v_ms,
                       None if ahead is None else ahead(speed, self.cfg.horizon, plant.dt))
        c0 = time.perf_counter()
        tally = self.tally
        tally.at_rest = tally.at_rest + plant.dt if math.hypot(*c.v_actual) < 1e-5 else 0.0
        self.records.append(Step(
            t=round(k * plant.dt_phys, 9), tick=tally.ticks - 1, line=inputs.line,
            state=self.tick_state, action=inputs.action, alpha=inputs.alpha, user=inputs.user,
            at_goal=self.at_goal, surgeon_action=inputs.surgeon_action,
            held=self.held, goal=goal, gripper=str(self.outputs["gripper"]), speed=speed,
            limit=speed * self.cfg.u_max, **c._asdict(),
        ))
        self.timings["recording"] += time.perf_counter() - c0

    def _result(self) -> Replay:
        tally, plant = self.tally, self.plant
        end_time = len(self.records) * plant.dt
        invalid = tuple(
            (n, str(e.invalid))
            for n, e in enumerate(self.expected or (), start=1) if e.invalid is not None
        )
        outcome = _outcome(
            self.records, self.cfg, world=self.world, tally=tally,
            task_time=end_time if tally.task_time is None else tally.task_time,
            collision=plant.collision, fallbacks=plant.fallbacks, invalid=len(invalid),
        )
        return Replay(
            spec=self.spec, outcome=outcome, records=tuple(self.records), config=self.cfg,
            seed=self.seed, samples=len(self.samples), ticks=tally.ticks,
            timings={**self.timings, **plant.timings}, invalid=invalid,
        )


def replay(
    spec: Spec,
    samples: Sequence[Mapping[str, Any] | BadLine],
    seed: int = 0,
    config: ReplayConfig | None = None,
    segmenter: Segmenter | None = None,
) -> Replay:
    """Replay ``samples`` (as :func:`automaton.read_trace` yields them) in the proxy.

    Parameters
    ----------
    spec
        A pick-and-place-like spec: inputs ``action`` and ``alpha`` (``user``, ``at_goal``
        optional), outputs ``goal`` (none, ring, target, home), ``gripper``, ``speed``.
    samples
        One per tick; invalid samples are replayed as invalid ticks, as ``taskvet run`` does.
        A sample's ``_surgeon`` field (a recorded run's, :class:`SurgeonCommand`) drives the
        surgeon's tool exactly; a trace of such samples ends with its last sample.
    seed
        Seeds the surgeon's motion (style, path bow, tremor); same seed, same replay.
    config
        Rates and tolerances (:class:`ReplayConfig`).
    segmenter
        A :class:`perception.Segmenter` (e.g. ``perception.load_segmenter("models/tifc.pt")``)
        that reads the proxy's kinematics every tick, laid out as the perception benchmark's
        features (:func:`features`); its action and alpha then replace the trace's as the
        supervisor's inputs (an invalid estimate is an invalid tick), while the trace's action
        still drives the surgeon. The trace's own run stays the reference for realisability.

    Raises
    ------
    ReplayError
        The spec lacks what the proxy needs, the trace is empty, or the rates do not divide.
    """
    cfg = ReplayConfig() if config is None else config
    return _Loop(spec, samples, seed=seed, config=cfg, segmenter=segmenter).run()


def run_live(spec: Spec, source: LiveSource, *, seed: int = 0, config: ReplayConfig | None = None,
             segmenter: Segmenter | None = None) -> tuple[Replay, list[Mapping[str, Any]]]:
    """Run the closed loop on samples that ``source`` makes as it goes; returns the replay
    and the samples (a trace that :func:`replay` reproduces, with the same ``segmenter``)."""
    cfg = ReplayConfig() if config is None else config
    loop = _Loop(spec, (), seed=seed, config=cfg, segmenter=segmenter, live=source)
    result = loop.run()
    return result, [s for s in loop.samples if isinstance(s, Mapping)]


def _perceived(sample: dict[str, Any], estimate: Estimate | None) -> dict[str, Any] | BadLine:
    """The sample with perception's reading in place of the trace's action and alpha."""
    if estimate is None:
        return sample
    if not estimate.valid or estimate.alpha is None or estimate.action is None:
        return BadLine(f"perception: {estimate.reason or 'no estimate'}")
    return {**sample, "action": estimate.action, "alpha": float(estimate.alpha)}


def _ms_annotation(sample: Mapping[str, Any], line: int) -> tuple[float, float]:
    value = sample["_ms"]
    ok = (
        isinstance(value, list) and len(value) == 2
        and all(isinstance(c, int | float) and not isinstance(c, bool) for c in value)
        and all(math.isfinite(c) and abs(c) < 1.0 for c in value)
    )
    if not ok:
        raise ReplayError(
            f"trace line {line}: field '_ms': expected the surgeon's tip goal as [x, y] in "
            f"metres (|x|, |y| < 1), got {json.dumps(value)}"
        )
    return (float(value[0]), float(value[1]))


def _initial_outputs(spec: Spec, sup: Any) -> dict[str, Any]:
    """The initial state's outputs (constants by the spec language's rule)."""
    first = sup.initial()
    name = sup.state_names[first.state]
    values = dict(spec.states[name].outputs)
    values["speed"] = float(values["speed"])  # type: ignore[arg-type]
    return values


def _outcome(
    records: list[Step], cfg: ReplayConfig, *, world: PickAndPlace, tally: _Tally,
    task_time: float, collision: bool, fallbacks: int, invalid: int,
) -> Outcome:
    sampled = min((r.clearance for r in records), default=math.inf)
    between = min(min((r.clearance_between for r in records), default=math.inf), sampled)
    ratio = 0.0
    for r in records:
        v = math.hypot(*r.v_actual)
        vc = math.hypot(*r.v_cmd)
        v = max(v, vc)
        if r.limit > 0.0:
            ratio = max(ratio, v / r.limit)
        elif v > 1e-9:
            ratio = math.inf
    speed_ok = ratio <= 1.0 + cfg.speed_tolerance
    tol = cfg.clearance_tolerance
    target = world.ring_target()
    safe = (
        sampled >= cfg.d_s - tol and between >= cfg.d_s - tol and speed_ok and not collision
    )
    return Outcome(
        realisable=tally.realisable,
        diverged_at=tally.diverged_at,
        divergence=tally.divergence,
        ring_delivered=target == world.layout.ring_colour,
        min_clearance=sampled,
        min_clearance_between=between,
        d_s=cfg.d_s,
        speed_ok=speed_ok,
        max_speed_ratio=ratio,
        task_time=round(task_time, 9),
        states_visited=tuple(tally.visited),
        safe=safe,
        ring_target=target,
        collision=collision,
        fallbacks=fallbacks,
        held_ticks=tally.held_ticks,
        invalid_samples=invalid,
        missed_grasps=world.missed_grasps[_AS],
        at_goal_mismatches=tally.mismatches,
    )
