"""The 2D pymunk proxy of the pick-and-place task: tools, ring, targets, physics.

This is the only module of taskvet that imports pymunk (lazily, inside :class:`Scene`), so
``import verify`` stays light. Units are metres and seconds; the plane is the thesis's planar
workspace, with the trocars above the table (y up).

A tool is a capsule whose shaft runs from its fixed trocar through its tip: a kinematic pymunk
body placed at the tip, turned toward the trocar, whose segment shape reaches the trocar.
Tools are driven by velocity only (:meth:`Scene.set_velocity`), never teleported; the angular
velocity is chosen every step so that the shaft still passes through the trocar after the step,
and the shaft's length (the part inside the patient) follows before any query. Distances
between capsules are exact segment-to-segment distances (:func:`mpc.segment_distance`), since
pymunk's ``shapes_collide`` crashes on separated shapes in pymunk 7; overlaps are confirmed
with ``Space.shape_query`` and point distances with ``Shape.point_query``, after
``Space.reindex_shapes_for_body`` so that queries never see stale geometry.

>>> scene = Scene()
>>> scene.add_tool("a", trocar=(0.05, 0.10), tip=(0.04, 0.0), radius=0.0025)
>>> scene.add_tool("b", trocar=(-0.05, 0.10), tip=(-0.04, 0.0), radius=0.0025)
>>> scene.set_velocity("a", (-0.01, 0.0))
>>> for _ in range(100):
...     scene.step(0.01)
>>> [round(float(c), 4) for c in scene.tip("a")]
[0.03, 0.0]
>>> round(scene.clearance("a", "b"), 4)  # 70 mm apart at the tips, minus both radii
0.065
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from automaton.errors import MissingExtraError
from mpc import segment_distance

__all__ = ["Layout", "PickAndPlace", "Scene"]

FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float]


def _pymunk() -> Any:
    try:
        import pymunk
    except ImportError:  # pragma: no cover - depends on the environment
        raise MissingExtraError("the 2D proxy needs pymunk", "proxy") from None
    return pymunk


@dataclass(frozen=True, slots=True)
class Layout:
    """Geometry of the pick-and-place scene, in metres (after the perception benchmark's
    unit-square layout, scaled by ``scale`` about the centre).

    The assistant (AS) enters through the right trocar, the surgeon (MS) through the left; the
    ring lies bottom left, the exchange area is in the middle, three coloured targets bottom
    right; the ring's colour names the right target. A tool holds the ring by its rim: the
    assistant by the right side, the surgeon by the left.
    """

    assist_trocar: Point = (0.05, 0.10)
    surgeon_trocar: Point = (-0.05, 0.10)
    assist_home: Point = (0.0456, 0.042)
    surgeon_start: Point = (-0.0456, 0.042)
    surgeon_retreat: Point = (-0.03, 0.03)
    ring: Point = (-0.03, -0.025)
    ring_radius: float = 0.006
    exchange: Point = (0.0, 0.0144)
    exchange_radius: float = 0.012
    targets: tuple[tuple[str, Point], ...] = (
        ("red", (0.018, -0.038)),
        ("green", (0.034, -0.044)),
        ("blue", (0.046, -0.026)),
    )
    target_radius: float = 0.007
    ring_colour: str = "red"
    tool_radius: float = 0.0025
    surgeon_radius: float = 0.0025
    grasp_reach: float = 0.003
    at_goal_tolerance: float = 0.002
    scale: float = 0.12

    def target(self, colour: str | None = None) -> Point:
        """Centre of the target of ``colour`` (default: the ring's colour, the right one)."""
        want = self.ring_colour if colour is None else colour
        for name, pos in self.targets:
            if name == want:
                return pos
        raise KeyError(want)

    def to_unit(self, p: npt.ArrayLike) -> FloatArray:
        """Plane coordinates in the perception benchmark's unit square."""
        out: FloatArray = np.asarray(p, dtype=np.float64) / self.scale + 0.5
        return out


class Scene:
    """A pymunk space with velocity-driven tool capsules through fixed trocars.

    Tools and markers are sensors (pymunk computes no contact response for them): the tools
    move exactly as commanded, and contacts are found by :meth:`overlapping`.
    """

    def __init__(self) -> None:
        pm = _pymunk()
        self._pm = pm
        self.space = pm.Space()
        self._tools: dict[str, tuple[Any, Any, FloatArray, float]] = {}
        self._cmd: dict[str, FloatArray] = {}
        self._cmd_xy: dict[str, tuple[float, float]] = {}
        self._stale = False
        self.time = 0.0

    # -------------------------------------------------------------- tools
    def add_tool(self, name: str, *, trocar: Sequence[float], tip: Sequence[float],
                 radius: float) -> None:
        """Add a tool capsule from ``trocar`` through ``tip`` (kinematic, at rest)."""
        pm = self._pm
        tro = np.asarray(trocar, dtype=np.float64)
        tp = np.asarray(tip, dtype=np.float64)
        body = pm.Body(body_type=pm.Body.KINEMATIC)
        body.position = (float(tp[0]), float(tp[1]))
        rel = tro - tp
        body.angle = math.atan2(float(rel[1]), float(rel[0]))
        shape = pm.Segment(body, (0.0, 0.0), (float(np.hypot(*rel)), 0.0), float(radius))
        shape.sensor = True
        self.space.add(body, shape)
        self._tools[name] = (body, shape, tro, float(radius))
        self._cmd[name] = np.zeros(2)
        self._cmd_xy[name] = (0.0, 0.0)

    def add_marker(self, position: Sequence[float], radius: float) -> Any:
        """A static circular area (target, exchange area), for point queries."""
        pm = self._pm
        shape = pm.Circle(self.space.static_body, float(radius),
                          (float(position[0]), float(position[1])))
        shape.sensor = True
        self.space.add(shape)
        return shape

    def set_velocity(self, name: str, velocity: Sequence[float] | FloatArray) -> None:
        """The tip velocity (m/s) of tool ``name`` from now on."""
        self._cmd[name] = np.asarray(velocity, dtype=np.float64).copy()
        self._cmd_xy[name] = (float(self._cmd[name][0]), float(self._cmd[name][1]))

    def step(self, dt: float) -> None:
        """Advance the physics by ``dt`` seconds."""
        pi, two_pi = math.pi, 2.0 * math.pi
        for name, (body, _shape, tro, _r) in self._tools.items():
            vx, vy = self._cmd_xy[name]
            px, py = body.position
            target = math.atan2(tro[1] - (py + dt * vy), tro[0] - (px + dt * vx))
            turn = (target - body.angle + pi) % two_pi - pi
            body.velocity = (vx, vy)
            body.angular_velocity = turn / dt
        self.space.step(dt)
        self._stale = True
        self.time += dt

    def _sync(self) -> None:
        """Fit every shaft's length to its trocar and reindex, so queries see the geometry
        of now (done lazily, before the first query after a step)."""
        if not self._stale:
            return
        for body, shape, tro, _r in self._tools.values():
            px, py = body.position
            shape.unsafe_set_endpoints((0.0, 0.0), (math.hypot(tro[0] - px, tro[1] - py), 0.0))
            self.space.reindex_shapes_for_body(body)
        self._stale = False

    def tip_xy(self, name: str) -> tuple[float, float]:
        """Tip position of tool ``name`` as two floats (cheaper than :meth:`tip`)."""
        x, y = self._tools[name][0].position
        return (x, y)

    # -------------------------------------------------------------- reading
    def tip(self, name: str) -> FloatArray:
        """Tip position of tool ``name``."""
        return np.array(self._tools[name][0].position, dtype=np.float64)

    def velocity(self, name: str) -> FloatArray:
        """Tip velocity of tool ``name`` as the physics integrates it."""
        return np.array(self._tools[name][0].velocity, dtype=np.float64)

    def shaft(self, name: str) -> tuple[FloatArray, FloatArray, float]:
        """Shaft of tool ``name`` as pymunk has it: (trocar end, tip end, radius), world frame."""
        self._sync()
        body, shape, _tro, r = self._tools[name]
        a = np.array(body.local_to_world(shape.b), dtype=np.float64)
        b = np.array(body.local_to_world(shape.a), dtype=np.float64)
        return a, b, r

    def clearance(self, first: str, second: str) -> float:
        """Surface-to-surface distance between two tool capsules (negative: overlap)."""
        _b, _s, ta, ra = self._tools[first]
        _b2, _s2, tb, rb = self._tools[second]
        d = float(segment_distance(ta, self.tip_xy(first), tb, self.tip_xy(second)))
        return d - ra - rb

    def overlapping(self, first: str, second: str) -> bool:
        """True when pymunk's shape query finds the two capsules touching."""
        self._sync()
        other = self._tools[second][1]
        return any(hit.shape is other for hit in self.space.shape_query(self._tools[first][1]))

    def point_distance(self, shape: Any, point: Sequence[float] | FloatArray) -> float:
        """Distance from ``point`` to a shape's surface (negative inside), by point query."""
        self._sync()
        return float(shape.point_query((float(point[0]), float(point[1]))).distance)


class PickAndPlace:
    """The task scene: assistant and surgeon tools, the ring, the exchange area, three
    targets and a home position, on a :class:`Scene`.

    The ring is held by its rim: by the assistant at ``ring + (r, 0)``, by the surgeon at
    ``ring − (r, 0)``. :meth:`grip` applies a gripper command: closing within
    ``grasp_reach`` of the grasp point attaches the ring as it lies (taking it over from the
    surgeon; it then moves with the tip at a fixed offset), opening drops it where it is.
    """

    AS = "assistant"
    MS = "surgeon"

    def __init__(self, layout: Layout | None = None) -> None:
        self.layout = lay = Layout() if layout is None else layout
        self.scene = Scene()
        self.scene.add_tool(self.AS, trocar=lay.assist_trocar, tip=lay.assist_home,
                            radius=lay.tool_radius)
        self.scene.add_tool(self.MS, trocar=lay.surgeon_trocar, tip=lay.surgeon_start,
                            radius=lay.surgeon_radius)
        self.ring = np.array(lay.ring, dtype=np.float64)
        self.holder: str | None = None
        self.missed_grasps = {self.AS: 0, self.MS: 0}
        self._offset = np.zeros(2)
        self.gripper_closed = {self.AS: False, self.MS: False}
        self.jaw = {self.AS: 1.0, self.MS: 1.0}
        self.ring_visible = True
        self._ring_seen = self.ring.copy()
        self.target_shapes = {
            name: self.scene.add_marker(pos, lay.target_radius) for name, pos in lay.targets
        }
        self.exchange_shape = self.scene.add_marker(lay.exchange, lay.exchange_radius)

    # -------------------------------------------------------------- geometry
    def grasp_point(self, who: str) -> FloatArray:
        """Where tool ``who`` holds the ring now."""
        side = 1.0 if who == self.AS else -1.0
        out: FloatArray = self.ring + np.array([side * self.layout.ring_radius, 0.0])
        return out

    def goal_position(self, goal: str) -> FloatArray | None:
        """The assistant's tip position for a supervisor goal (None for ``none``)."""
        lay = self.layout
        if goal == "ring":
            return self.grasp_point(self.AS)
        if goal == "target":
            out: FloatArray = np.add(lay.target(), (lay.ring_radius, 0.0))
            return out
        if goal == "home":
            return np.asarray(lay.assist_home, dtype=np.float64)
        return None

    def at_goal(self, goal: str) -> bool:
        """The plant's ``at_goal``: the assistant's tip within tolerance of its goal."""
        pos = self.goal_position(goal)
        if pos is None:
            return False
        dist = float(np.hypot(*(self.scene.tip(self.AS) - pos)))
        return dist <= self.layout.at_goal_tolerance

    def goal_distance(self, goal: str) -> float:
        """Distance of the assistant's tip to its goal (inf for ``none``)."""
        pos = self.goal_position(goal)
        return math.inf if pos is None else float(np.hypot(*(self.scene.tip(self.AS) - pos)))

    # -------------------------------------------------------------- ring
    def grip(self, who: str, closed: bool) -> None:
        """Apply a gripper command of tool ``who``."""
        was = self.gripper_closed[who]
        self.gripper_closed[who] = closed
        self.jaw[who] = 0.0 if closed else 1.0
        if closed and not was:
            reach = float(np.hypot(*(self.scene.tip(who) - self.grasp_point(who))))
            if reach <= self.layout.grasp_reach and self.holder != who:
                self.holder = who  # takes the ring over (the exchange), as it lies
                self._offset = self.ring - self.scene.tip(who)
            elif self.holder != who:
                self.missed_grasps[who] += 1
        elif not closed and was and self.holder == who:
            self.holder = None  # drops it where it is

    def set_jaw(self, who: str, opening: float) -> None:
        """The jaw opening of tool ``who`` as a camera or encoder reads it (1 open, 0 closed),
        while its gripper is moving; :meth:`grip` sets it to the end value."""
        self.jaw[who] = float(opening)

    def set_ring_visible(self, visible: bool) -> None:
        """Whether the ring tracker sees the ring; while it does not, :meth:`ring_seen` keeps
        the last position it saw."""
        if self.ring_visible and not visible:
            self._ring_seen = self.ring.copy()
        self.ring_visible = visible

    def ring_seen(self) -> FloatArray:
        """The ring's position as the tracker reports it (the last one seen while lost)."""
        out: FloatArray = (self.ring if self.ring_visible else self._ring_seen).copy()
        return out

    def release_by(self, who: str) -> None:
        """Tool ``who`` lets go (its gripper opens)."""
        self.grip(who, False)

    def step(self, dt: float) -> None:
        """Advance the physics; a held ring moves with its holder's tip."""
        self.scene.step(dt)
        if self.holder is not None:
            x, y = self.scene.tip_xy(self.holder)
            self.ring = np.array([x + self._offset[0], y + self._offset[1]])

    def ring_target(self) -> str | None:
        """The target the free ring lies on (its centre inside the target), or None."""
        if self.holder is not None:
            return None
        for name, shape in self.target_shapes.items():
            if self.scene.point_distance(shape, self.ring) <= 0.0:
                return name
        return None

    def clearance(self) -> float:
        """Clearance between the assistant's and the surgeon's capsules."""
        return self.scene.clearance(self.AS, self.MS)

    def shafts(self) -> FloatArray:
        """Both shafts as an array (2 tools, 2 ends (trocar, tip), 2 coordinates)."""
        out = np.empty((2, 2, 2))
        for k, who in enumerate((self.AS, self.MS)):
            a, b, _ = self.scene.shaft(who)
            out[k, 0], out[k, 1] = a, b
        return out
