"""The physical side of the closed loop: the assistant's tool under the MPC, the surgeon's
tool, the ring and pymunk, advanced one control step at a time.

:class:`Plant` is shared by the trace replay (:mod:`verify.proxy.replay`) and the closed-loop
episodes (:mod:`verify.proxy.episodes`), so both see the same physics, the same controller and
the same clearance measurement. :func:`features` is what perception reads from the scene.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from automaton import TaskvetError
from mpc import segment_distance
from verify.proxy.scene import Layout, PickAndPlace

__all__ = ["Control", "Plant", "ReplayConfig", "ReplayError", "features", "steps_per"]

_AS, _MS = PickAndPlace.AS, PickAndPlace.MS
FloatArray = np.ndarray[Any, np.dtype[np.float64]]


class ReplayError(TaskvetError, ValueError):
    """The spec or the trace cannot be replayed in the proxy (the message says why)."""


@dataclass(frozen=True, slots=True)
class ReplayConfig:
    """Rates, controller settings and tolerances of the closed loop in the proxy.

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


def steps_per(rate_period: float, base_hz: int, what: str) -> int:
    """How many physics steps of ``1 / base_hz`` s make ``rate_period``; an error when they
    are not a whole number."""
    n = rate_period * base_hz
    k = round(n)
    if k < 1 or abs(n - k) > 1e-9:
        raise ReplayError(
            f"{what} ({rate_period} s) must be a whole number of physics steps of "
            f"1/{base_hz} s; change the period or ReplayConfig.physics_hz"
        )
    return k


def _pt(p: Sequence[float] | FloatArray) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


class Control(NamedTuple):
    """What one control step did: the command and the scene at its start, the clearance at
    its start and the smallest one over it, and the velocity the physics integrated (the
    fields of :class:`verify.proxy.replay.Step` of the same names)."""

    goal_pos: tuple[float, float]
    v_cmd: tuple[float, float]
    waypoint: tuple[float, float]
    mpc_status: str
    tip: tuple[float, float]
    surgeon_tip: tuple[float, float]
    ring: tuple[float, float]
    holder: str
    clearance: float
    clearance_between: float
    v_actual: tuple[float, float]


class Plant:
    """The assistant's tool driven by :class:`mpc.MPC` at ``1 / dt`` Hz, the surgeon's tool
    at a given velocity, pymunk at ``physics_hz`` in between.

    ``fallbacks`` counts MPC fallback steps, ``collision`` whether the capsules ever touched,
    ``timings`` the seconds spent in the MPC and the physics.
    """

    def __init__(self, world: PickAndPlace, config: ReplayConfig, per_mpc: int) -> None:
        from mpc import MPC, MPCConfig

        lay = world.layout
        self.world, self.config, self.per_mpc = world, config, per_mpc
        self.dt_phys = 1.0 / config.physics_hz
        self.dt = per_mpc * self.dt_phys
        self._ctrl = MPC(MPCConfig(
            trocars=(lay.assist_trocar,), dt=self.dt, horizon=config.horizon,
            u_max=config.u_max, d_s=config.d_s, tool_radius=lay.tool_radius,
        ))
        self._theta = 0.0
        self._hist = np.empty((per_mpc + 1, 2, 2))
        self.fallbacks = 0
        self.collision = False
        self.timings = {"mpc": 0.0, "physics": 0.0}

    def step(self, goal: str, speed: float, surgeon_velocity: FloatArray,
             speed_ahead: Sequence[float] | None = None) -> Control:
        """Command the assistant toward ``goal`` at speed scale ``speed`` (0 stops it), move
        the surgeon's tool at ``surgeon_velocity``, and advance one control step.

        ``speed_ahead`` (one value per interval of the horizon) is the predicted speed scale
        the MPC plans with instead of holding ``speed`` (:mod:`verify.proxy.lookahead`)."""
        from mpc import Capsule, Obstacle

        clock = time.perf_counter
        c0 = clock()
        world, lay = self.world, self.world.layout
        tip = world.scene.tip(_AS)
        gp = world.goal_position(goal)
        goal_pos = tip if gp is None else gp
        world.scene.set_velocity(_MS, surgeon_velocity)
        if speed <= 0.0:
            v_cmd, waypoint, status = np.zeros(2), goal_pos, "stopped"
        else:
            obstacle = Obstacle(
                Capsule(lay.surgeon_trocar, _pt(world.scene.tip(_MS)), lay.surgeon_radius),
                velocity_a=(0.0, 0.0), velocity_b=_pt(surgeon_velocity),
            )
            res = self._ctrl.step([tip[0], tip[1], self._theta], [goal_pos[0], goal_pos[1], 0.0],
                                  alpha=min(1.0, speed), obstacles=[obstacle],
                                  alpha_ahead=speed_ahead)
            v_cmd = np.array(res.u[0, :2])
            self._theta += self.dt * float(res.u[0, 2])
            waypoint = np.array(res.waypoints[0])
            status = res.status.value
            self.fallbacks += 0 if res.status.ok else 1
        world.scene.set_velocity(_AS, v_cmd)
        c1 = clock()
        start_ms = world.scene.tip(_MS)
        ring_now, holder_now = _pt(world.ring), world.holder or ""
        clear_now = world.clearance()
        hist = self._hist
        hist[0, 0], hist[0, 1] = tip, start_ms
        tip_xy = world.scene.tip_xy
        for j in range(self.per_mpc):
            world.step(self.dt_phys)
            hist[j + 1, 0] = tip_xy(_AS)
            hist[j + 1, 1] = tip_xy(_MS)
        self.collision = self.collision or world.scene.overlapping(_AS, _MS)
        self.timings["mpc"] += c1 - c0
        self.timings["physics"] += clock() - c1
        return Control(
            goal_pos=_pt(goal_pos), v_cmd=_pt(v_cmd), waypoint=_pt(waypoint), mpc_status=status,
            tip=_pt(tip), surgeon_tip=_pt(start_ms), ring=ring_now, holder=holder_now,
            clearance=clear_now, clearance_between=_between(hist, lay),
            v_actual=_pt((hist[-1, 0] - hist[0, 0]) / self.dt),
        )


def _between(tips: FloatArray, lay: Layout) -> float:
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


def features(world: PickAndPlace) -> list[float]:
    """The proxy's kinematics as one perception frame, laid out like the perception
    benchmark's (:data:`perception.synthetic.FEATURES`: ``ms_x, ms_y, ms_grip, as_x, as_y,
    as_grip, ring_x, ring_y, ring_visible``; positions in its unit square, grip 1 open, 0
    closed; the ring as its tracker reports it)."""
    lay = world.layout
    ms = lay.to_unit(world.scene.tip_xy(_MS))
    ts = lay.to_unit(world.scene.tip_xy(_AS))
    ring = lay.to_unit(world.ring_seen())
    return [
        float(ms[0]), float(ms[1]), world.jaw[_MS],
        float(ts[0]), float(ts[1]), world.jaw[_AS],
        float(ring[0]), float(ring[1]), 1.0 if world.ring_visible else 0.0,
    ]
