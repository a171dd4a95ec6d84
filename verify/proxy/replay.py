"""Closed-loop replay of a trace in the 2D proxy (issue 7): supervisor → MPC → pymunk.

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
(False, 5)
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from automaton import BadLine, Spec, TaskvetError, compile
from automaton.model import EnumDomain
from verify.proxy.scene import Layout, PickAndPlace, segment_distance

if TYPE_CHECKING:
    from perception import Estimate, Segmenter

__all__ = ["Outcome", "Replay", "ReplayConfig", "ReplayError", "Step", "features", "replay"]

_AS, _MS = PickAndPlace.AS, PickAndPlace.MS


class ReplayError(TaskvetError, ValueError):
    """The spec or the trace cannot be replayed in the proxy (the message says why)."""


@dataclass(frozen=True, slots=True)
class ReplayConfig:
    """Rates, controller settings and tolerances of a replay.

    Attributes
    ----------
    physics_hz, mpc_hz
        Rates of pymunk and of the MPC (the supervisor runs at the spec's period).
    horizon, u_max, d_s
        The MPC's horizon (steps), speed limit (m/s) and safety distance (m).
    max_wait
        Seconds a sample claiming ``at_goal`` is held while the arm is still moving.
    settle
        Seconds the last inputs are kept after the trace, until the arm is at rest.
    clearance_tolerance, speed_tolerance
        Accepted round-off: metres below ``d_s``; relative excess over ``α·u_max``.
    """

    physics_hz: int = 100
    mpc_hz: int = 10
    horizon: int = 20
    u_max: float = 0.03
    d_s: float = 0.003
    max_wait: float = 30.0
    settle: float = 30.0
    clearance_tolerance: float = 1e-6
    speed_tolerance: float = 1e-6
    layout: Layout = field(default_factory=Layout)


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


def _steps_per(rate_period: float, base_hz: int, what: str) -> int:
    n = rate_period * base_hz
    k = round(n)
    if k < 1 or abs(n - k) > 1e-9:
        raise ReplayError(
            f"{what} ({rate_period} s) must be a whole number of physics steps of "
            f"1/{base_hz} s; change the period or ReplayConfig.physics_hz"
        )
    return k


def _pt(p: Sequence[float] | np.ndarray[Any, Any]) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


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
    from mpc import MPC, Capsule, MPCConfig, Obstacle

    cfg = ReplayConfig() if config is None else config
    _check_spec(spec)
    if not samples:
        raise ReplayError("the trace has no samples; give at least one JSON object line")
    period = float(spec.period)
    per_tick = _steps_per(period, cfg.physics_hz, "the spec's period")
    per_mpc = _steps_per(1.0 / cfg.mpc_hz, cfg.physics_hz, "the MPC's period")
    if per_tick % per_mpc:
        if per_tick > per_mpc:
            raise ReplayError(
                f"the spec's period ({period} s) must be a multiple of the MPC's "
                f"({per_mpc / cfg.physics_hz} s), or shorter"
            )
        per_mpc = per_tick  # a faster supervisor: the MPC runs at its rate
        cfg = replace(cfg, mpc_hz=round(cfg.physics_hz / per_tick))
    dt_phys = 1.0 / cfg.physics_hz
    dt_mpc = per_mpc * dt_phys
    has_at_goal = "at_goal" in spec.inputs
    defaults = {n for n, i in spec.inputs.items() if i.default is not None}

    scripted = [
        _ms_annotation(s, n) if isinstance(s, Mapping) and "_ms" in s else None
        for n, s in enumerate(samples, start=1)
    ]
    sup = compile(spec)
    expected = sup.run(samples)
    final = {n for n, s in spec.states.items() if s.final}
    world = PickAndPlace(cfg.layout)
    lay = world.layout
    surgeon = _Surgeon(world, seed, dt_mpc)
    ctrl = MPC(MPCConfig(
        trocars=(lay.assist_trocar,), dt=dt_mpc, horizon=cfg.horizon, u_max=cfg.u_max,
        d_s=cfg.d_s, tool_radius=lay.tool_radius,
    ))
    timings = {"supervisor": 0.0, "mpc": 0.0, "physics": 0.0, "recording": 0.0}
    clock = time.perf_counter

    state = sup.initial()
    tick_state = sup.state_names[state.state]
    outputs = _initial_outputs(spec, sup)
    records: list[Step] = []
    visited: list[str] = [tick_state]
    realisable, diverged_at, divergence = True, None, ""
    i = 0  # next sample
    wait = 0.0
    settle = 0.0
    at_rest = 0.0
    held_ticks = 0
    mismatches = 0
    theta = 0.0
    last_sample: Mapping[str, Any] | None = None
    last_line = 0
    action, alpha, user = "A01", 0.0, "none"
    surgeon_action = "A01"
    ms_goal: tuple[float, float] | None = None
    task_time: float | None = None
    fallbacks = 0
    collision = False
    v_cmd = np.zeros(2)
    waypoint = world.scene.tip(_AS)
    status = "stopped"
    n_ticks = 0
    k = 0
    max_steps = int((len(samples) * period + cfg.settle + cfg.max_wait * 4) * cfg.physics_hz) + 1
    at_goal = False
    held = False
    tip_hist = np.empty((per_mpc + 1, 2, 2))
    while k < max_steps:
        if k % per_tick == 0:
            c0 = clock()
            t_now = (n_ticks + 1) * period
            at_goal = world.at_goal(str(outputs["goal"]))
            held = False
            estimate = None
            if segmenter is not None:
                estimate = segmenter.update(features(world), t_now)
            if i < len(samples):
                raw, line, exp = samples[i], i + 1, expected[i]
                claim: object = None
                if isinstance(raw, BadLine) or exp.invalid is not None:
                    feed: Mapping[str, Any] | BadLine = BadLine(
                        str(exp.invalid or getattr(raw, "reason", "invalid"))
                    )
                else:
                    sample = dict(raw)
                    surgeon_action = str(sample.get("action", surgeon_action))
                    claim = sample.get("at_goal") if has_at_goal else None
                    sample["t"] = t_now
                    if has_at_goal:
                        sample["at_goal"] = at_goal
                    feed = sample
                    last_sample, last_line = sample, line
                    feed = _perceived(sample, estimate)
                new_state, tick = sup.step(state, feed)
                material = False
                if isinstance(claim, bool) and claim != at_goal and isinstance(feed, dict):
                    # does the trace's value change what the supervisor does?
                    alt_state, alt_tick = sup.step(state, {**feed, "at_goal": claim})
                    material = alt_state != new_state or alt_tick.transition != tick.transition
                    mismatches += 0 if material else 1
                if realisable and material:
                    realisable, diverged_at = False, i
                    divergence = (
                        f"tick {i} (trace line {line}): the trace has at_goal="
                        f"{'true' if claim else 'false'}, the proxy gives "
                        f"{'true' if at_goal else 'false'} (the tool is "
                        f"{1000 * world.goal_distance(str(outputs['goal'])):.1f} mm from its "
                        f"goal '{outputs['goal']}'), so the supervisor would enter "
                        f"{alt_tick.state}, not {tick.state}"
                    )
                elif realisable and tick.state != exp.state:
                    realisable, diverged_at = False, i
                    divergence = (
                        f"tick {i} (trace line {line}): in the loop the supervisor enters "
                        f"{tick.state}, on the trace alone {exp.state} (the proxy's at_goal is "
                        f"{'true' if at_goal else 'false'})"
                    )
                held = (material and claim is True and float(outputs["speed"]) > 0.0
                        and wait < cfg.max_wait)
                if held:
                    wait += period
                    held_ticks += 1
                else:
                    wait = 0.0
                    i += 1
            else:
                if last_sample is None or settle >= cfg.settle - 1e-9 or (
                    at_rest >= 1.0 - 1e-9 and surgeon.idle
                ):
                    break
                feed = {
                    key: v for key, v in last_sample.items()
                    if key not in defaults or key == "at_goal"
                }
                feed["t"] = t_now
                if has_at_goal:
                    feed["at_goal"] = at_goal
                feed = _perceived(feed, estimate)
                line = last_line
                held = True
                settle += period
                new_state, tick = sup.step(state, feed)
            state = new_state
            n_ticks += 1
            tick_state = tick.state
            outputs = tick.outputs
            if tick_state != visited[-1] and tick_state not in visited:
                visited.append(tick_state)
            if isinstance(feed, dict) and tick.invalid is None:
                ms_goal = scripted[line - 1] or ms_goal
                action = str(feed.get("action", action))
                alpha = float(feed.get("alpha", alpha))
                user = str(feed.get("user", "none"))
            world.grip(_AS, outputs["gripper"] == "closed")
            if task_time is None and tick_state in final and world.at_goal(str(outputs["goal"])):
                task_time = t_now - period
            timings["supervisor"] += clock() - c0
        if k % per_mpc == 0:
            c0 = clock()
            goal = str(outputs["goal"])
            speed = float(outputs["speed"])
            tip = world.scene.tip(_AS)
            gp = world.goal_position(goal)
            goal_pos = tip if gp is None else gp
            v_ms = surgeon.velocity(surgeon_action, ms_goal)
            world.scene.set_velocity(_MS, v_ms)
            if speed <= 0.0:
                v_cmd = np.zeros(2)
                waypoint = goal_pos
                status = "stopped"
            else:
                ms_tip = world.scene.tip(_MS)
                obstacle = Obstacle(
                    Capsule(lay.surgeon_trocar, _pt(ms_tip), lay.surgeon_radius),
                    velocity_a=(0.0, 0.0), velocity_b=_pt(v_ms),
                )
                res = ctrl.step([tip[0], tip[1], theta], [goal_pos[0], goal_pos[1], 0.0],
                                alpha=min(1.0, speed), obstacles=[obstacle])
                v_cmd = np.array(res.u[0, :2])
                theta += dt_mpc * float(res.u[0, 2])
                waypoint = np.array(res.waypoints[0])
                status = res.status.value
                fallbacks += 0 if res.status.ok else 1
            world.scene.set_velocity(_AS, v_cmd)
            timings["mpc"] += clock() - c0
            c0 = clock()
            start_as, start_ms = tip, world.scene.tip(_MS)
            ring_now, holder_now = _pt(world.ring), world.holder or ""
            clear_now = world.clearance()
            tip_hist[0, 0], tip_hist[0, 1] = start_as, start_ms
            tip_xy = world.scene.tip_xy
            for j in range(per_mpc):
                world.step(dt_phys)
                tip_hist[j + 1, 0] = tip_xy(_AS)
                tip_hist[j + 1, 1] = tip_xy(_MS)
            k += per_mpc
            collision = collision or world.scene.overlapping(_AS, _MS)
            timings["physics"] += clock() - c0
            c0 = clock()
            between = _between(tip_hist, lay)
            v_act = (tip_hist[-1, 0] - tip_hist[0, 0]) / dt_mpc
            at_rest = at_rest + dt_mpc if float(np.hypot(*v_act)) < 1e-5 else 0.0
            records.append(Step(
                t=round((k - per_mpc) * dt_phys, 9), tick=n_ticks - 1, line=line,
                state=tick_state, action=action, alpha=alpha, user=user, at_goal=at_goal,
                surgeon_action=surgeon_action,
                held=held, goal=goal, gripper=str(outputs["gripper"]), speed=speed,
                limit=speed * cfg.u_max, v_cmd=_pt(v_cmd), v_actual=_pt(v_act),
                tip=_pt(start_as), surgeon_tip=_pt(start_ms), waypoint=_pt(waypoint),
                goal_pos=_pt(goal_pos), ring=ring_now, holder=holder_now,
                clearance=clear_now, clearance_between=between, mpc_status=status,
            ))
            timings["recording"] += clock() - c0
    end_time = len(records) * dt_mpc
    return Replay(
        spec=spec,
        outcome=_outcome(
            records, cfg, realisable, diverged_at, divergence, world,
            end_time if task_time is None else task_time, tuple(visited), collision,
            fallbacks, held_ticks, sum(1 for e in expected if e.invalid is not None),
            mismatches,
        ),
        records=tuple(records),
        config=cfg,
        seed=seed,
        samples=len(samples),
        ticks=n_ticks,
        timings=timings,
        invalid=tuple(
            (n, str(e.invalid)) for n, e in enumerate(expected, start=1) if e.invalid is not None
        ),
    )


def features(world: PickAndPlace) -> list[float]:
    """The proxy's kinematics as one perception frame, laid out like the perception
    benchmark's (:data:`perception.synthetic.FEATURES`: ``ms_x, ms_y, ms_grip, as_x, as_y,
    as_grip, ring_x, ring_y, ring_visible``; positions in its unit square, grip 1 open, 0
    closed)."""
    lay = world.layout
    ms = lay.to_unit(world.scene.tip_xy(_MS))
    ts = lay.to_unit(world.scene.tip_xy(_AS))
    ring = lay.to_unit(world.ring)
    return [
        float(ms[0]), float(ms[1]), 0.0 if world.gripper_closed[_MS] else 1.0,
        float(ts[0]), float(ts[1]), 0.0 if world.gripper_closed[_AS] else 1.0,
        float(ring[0]), float(ring[1]), 1.0,
    ]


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


def _between(tips: np.ndarray[Any, Any], lay: Layout) -> float:
    """Smallest clearance over a control step: at every physics step (pymunk's positions) and
    at 3 points between consecutive ones (both tips move linearly within a step)."""
    fr = np.linspace(0.0, 1.0, 5)[:-1]
    a = tips[:-1, None, :, :] * (1.0 - fr)[None, :, None, None] + \
        tips[1:, None, :, :] * fr[None, :, None, None]
    a = np.concatenate([a.reshape(-1, 2, 2), tips[-1:]], axis=0)

    d = segment_distance(
        np.asarray(lay.assist_trocar)[None], a[:, 0], np.asarray(lay.surgeon_trocar)[None], a[:, 1]
    )
    return float(np.min(d)) - lay.tool_radius - lay.surgeon_radius


def _outcome(
    records: list[Step], cfg: ReplayConfig, realisable: bool, diverged_at: int | None,
    divergence: str, world: PickAndPlace, task_time: float, visited: tuple[str, ...],
    collision: bool, fallbacks: int, held_ticks: int, invalid: int, mismatches: int,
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
        realisable=realisable,
        diverged_at=diverged_at,
        divergence=divergence,
        ring_delivered=target == world.layout.ring_colour,
        min_clearance=sampled,
        min_clearance_between=between,
        d_s=cfg.d_s,
        speed_ok=speed_ok,
        max_speed_ratio=ratio,
        task_time=round(task_time, 9),
        states_visited=visited,
        safe=safe,
        ring_target=target,
        collision=collision,
        fallbacks=fallbacks,
        held_ticks=held_ticks,
        invalid_samples=invalid,
        missed_grasps=world.missed_grasps[_AS],
        at_goal_mismatches=mismatches,
    )
