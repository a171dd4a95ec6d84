"""Value types and errors of :mod:`mpc` (no heavy imports here)."""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from automaton.errors import MissingExtraError, TaskvetError
from mpc._arrays import FloatArray, Point
from mpc._speed import SPATIAL_GENERATORS, speed_zonotope

__all__ = [
    "Capsule",
    "MPCConfig",
    "MPCConfigError",
    "MPCInputError",
    "MPCResult",
    "MPCStatus",
    "MissingExtraError",
    "Obstacle",
]



class MPCConfigError(TaskvetError, ValueError):
    """An :class:`MPCConfig` field is out of range; the message names the field and the value."""


class MPCInputError(TaskvetError, ValueError):
    """A bad argument to :meth:`MPC.step` or to a geometry function.

    NaN or infinite values, wrong shapes, alpha outside [0, 1], negative radii.
    """


def _point(value: object, what: str, dims: tuple[int, ...] = (2, 3)) -> Point:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MPCInputError(f"{what} must be a point of {dims} floats, got {value!r}") from exc
    if arr.ndim != 1 or arr.shape[0] not in dims:
        raise MPCInputError(f"{what} must be a point with {dims} coordinates, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise MPCInputError(f"{what} must be finite, got {value!r}; check the sensor reading")
    return tuple(float(c) for c in arr)


@dataclass(frozen=True, slots=True)
class Capsule:
    """A capsule: every point within ``radius`` of the segment from ``a`` to ``b``.

    Points have 2 (planar) or 3 coordinates; both ends of one capsule have the same number.
    A tool's capsule runs from its trocar (``a``) to its tip (``b``).

    >>> Capsule((0.0, 0.0), (0.0, 0.1), 0.004).length
    0.1
    """

    a: Point
    b: Point
    radius: float

    def __post_init__(self) -> None:
        a = _point(self.a, "Capsule.a")
        b = _point(self.b, "Capsule.b", (len(a),))
        r = float(self.radius)
        if not math.isfinite(r) or r < 0.0:
            raise MPCInputError(
                f"Capsule.radius must be a finite number >= 0, got {self.radius!r}"
            )
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "radius", r)

    @property
    def dim(self) -> int:
        """Number of coordinates of the end points (2 or 3)."""
        return len(self.a)

    @property
    def length(self) -> float:
        """Length of the axis segment."""
        return float(np.linalg.norm(np.subtract(self.b, self.a)))


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A capsule obstacle whose end points move at constant velocities over the horizon.

    ``velocity_a`` and ``velocity_b`` are the velocities (units/s) of ``capsule.a`` and
    ``capsule.b``; an empty tuple means at rest. A surgeon's tool pivoting about its trocar has
    ``velocity_a`` zero and ``velocity_b`` its tip velocity.
    """

    capsule: Capsule
    velocity_a: Point = ()
    velocity_b: Point = ()

    def __post_init__(self) -> None:
        if not isinstance(self.capsule, Capsule):
            raise MPCInputError(f"Obstacle.capsule must be a Capsule, got {self.capsule!r}")
        d = self.capsule.dim
        for name in ("velocity_a", "velocity_b"):
            value = getattr(self, name)
            v = (0.0,) * d if len(value) == 0 else _point(value, f"Obstacle.{name}", (d,))
            object.__setattr__(self, name, v)

    def at(self, t: float) -> Capsule:
        """The obstacle's capsule ``t`` seconds from now."""
        a = np.add(self.capsule.a, np.multiply(self.velocity_a, t))
        b = np.add(self.capsule.b, np.multiply(self.velocity_b, t))
        return Capsule(tuple(a.tolist()), tuple(b.tolist()), self.capsule.radius)


def _positive(name: str, value: float, *, strict: bool = True) -> None:
    ok = isinstance(value, int | float) and math.isfinite(value) and (
        value > 0 if strict else value >= 0
    )
    if not ok:
        bound = "> 0" if strict else ">= 0"
        raise MPCConfigError(f"MPCConfig.{name} must be a finite number {bound}, got {value!r}")


@dataclass(frozen=True, slots=True)
class MPCConfig:
    """Validated, frozen settings of an :class:`MPC` (SI units: m, s, rad).

    Parameters
    ----------
    trocars
        One fixed trocar point (remote centre of motion) per controlled arm, all with 2
        (planar) or 3 coordinates. The number of arms and the dimension come from here.
    dt
        Sampling time Δt of the single-integrator model x(k+1) = x(k) + Δt·u(k).
    horizon
        Prediction horizon N_p in steps.
    u_max, w_max
        Linear speed limit ‖u_lin‖ ≤ α·u_max and angular one |ω| ≤ α·w_max.
    d_s
        Safety distance between capsule surfaces (eq. 4.4).
    tool_radius
        Radius of each controlled tool's shaft capsule.
    solver
        ``"piqp"``: the linearised sparse QP (fast). ``"ipopt"``: the reference NLP with the
        exact distance and the exact norm speed limit.
    speed_generators
        Generators of the zonotope inscribed in the speed ball, the move being ``G w`` with
        the box ``|w_i| <= α·u_max·Δt`` (planar: any count >= 2, a regular polygon with twice
        as many sides; 3D: 3, 4, 6 or 10, the axes of a regular solid). The zonotope never lets
        the speed exceed α·u_max, reaches α·u_max along the far vertex (which the controller
        turns along the planned motion) and at least ``speed_efficiency``·α·u_max in every
        direction. The default 3 (a cube, 0.577 in 3D; a hexagon, 0.866 planar) is the fastest
        QP; 6 (0.851) follows the exact-norm reference more closely after turns at about
        0.5 ms more per step.
    use_waypoints
        Plan intermediate goals with Algorithm 1 (thesis § 4.2.3).
    escape_samples
        Escape points sampled around the obstacle end (Algorithm 1, line 5).
    waypoint_margin
        Extra clearance of escape points beyond the radii and d_s.
    waypoint_tolerance
        Once a tip is this close to its waypoint, the waypoint switches to the goal and stays
        there until the goal changes (thesis § 4.3.2).
    slack_weight
        L1 penalty on relaxing collision rows beyond the first step (the first step is hard).
    jump_tolerance
        A goal move larger than this (m) or an alpha change triggers a second QP iteration on
        the re-linearised constraints.
    swept
        Keep the clearance between samples too (one separating plane per interval, imposed on
        both of its end samples). ``False`` constrains the samples only — the baseline that
        dips below d_s between samples; kept for comparison.
    """

    trocars: tuple[Point, ...]
    dt: float = 0.1
    horizon: int = 20
    u_max: float = 0.03
    w_max: float = 0.5
    d_s: float = 0.003
    tool_radius: float = 0.0025
    solver: Literal["piqp", "ipopt"] = "piqp"
    speed_generators: int = 3
    use_waypoints: bool = True
    escape_samples: int = 16
    waypoint_margin: float = 0.002
    waypoint_tolerance: float = 0.001
    slack_weight: float = 1.0e4
    jump_tolerance: float = 1.0e-3
    swept: bool = True
    speed_efficiency: float = field(init=False, default=1.0)

    def __post_init__(self) -> None:
        try:
            trocars = tuple(
                _point(t, f"MPCConfig.trocars[{i}]") for i, t in enumerate(self.trocars)
            )
        except MPCInputError as exc:
            raise MPCConfigError(str(exc)) from None
        except TypeError:
            raise MPCConfigError(
                f"MPCConfig.trocars must be a sequence of points, got {self.trocars!r}"
            ) from None
        if not trocars:
            raise MPCConfigError("MPCConfig.trocars must hold one trocar point per arm, got none")
        if len({len(t) for t in trocars}) != 1:
            raise MPCConfigError(
                f"MPCConfig.trocars must all have the same dimension, got {self.trocars!r}"
            )
        object.__setattr__(self, "trocars", trocars)
        for name in ("dt", "u_max"):
            _positive(name, getattr(self, name))
        for name in (
            "w_max", "d_s", "tool_radius", "waypoint_margin", "waypoint_tolerance",
            "jump_tolerance",
        ):
            _positive(name, getattr(self, name), strict=False)
        _positive("slack_weight", self.slack_weight)
        if not isinstance(self.horizon, int) or isinstance(self.horizon, bool) or self.horizon < 1:
            raise MPCConfigError(f"MPCConfig.horizon must be an int >= 1, got {self.horizon!r}")
        if self.solver not in ("piqp", "ipopt"):
            raise MPCConfigError(
                f"MPCConfig.solver must be 'piqp' or 'ipopt', got {self.solver!r}"
            )
        gens = self.speed_generators
        valid = (
            isinstance(gens, int) and not isinstance(gens, bool)
            and (gens in SPATIAL_GENERATORS if self.dim == 3 else 2 <= gens <= 12)
        )
        if not valid:
            allowed = ", ".join(map(str, SPATIAL_GENERATORS)) if self.dim == 3 else "2 to 12"
            raise MPCConfigError(
                f"MPCConfig.speed_generators must be {allowed} for a {self.dim}D controller, "
                f"got {gens!r}"
            )
        if not isinstance(self.escape_samples, int) or self.escape_samples < 4:
            raise MPCConfigError(
                f"MPCConfig.escape_samples must be an int >= 4, got {self.escape_samples!r}"
            )
        _, eff, _ = speed_zonotope(self.dim, gens)
        object.__setattr__(self, "speed_efficiency", eff)

    @property
    def n_arms(self) -> int:
        """Number of controlled arms (one per trocar)."""
        return len(self.trocars)

    @property
    def dim(self) -> int:
        """Cartesian dimension of the workspace (2 planar, 3 spatial); the state is dim + 1."""
        return len(self.trocars[0])


class MPCStatus(enum.Enum):
    """Outcome of one :meth:`MPC.step`."""

    SOLVED = "solved"
    """The optimiser succeeded; ``u`` is its first move."""
    RELAXED = "relaxed"
    """Solved, but a collision row beyond the first step had to be relaxed (the executed move
    is still collision-free)."""
    FALLBACK_STOP = "fallback_stop"
    """The solve failed or its answer failed the safety check; the arms stop."""
    FALLBACK_RETRACT = "fallback_retract"
    """As ``FALLBACK_STOP``, but stopping is not clear of a moving obstacle, so the arms
    retract along their shafts toward their trocars."""

    @property
    def ok(self) -> bool:
        """True when ``u`` came from the optimiser."""
        return self in (MPCStatus.SOLVED, MPCStatus.RELAXED)


@dataclass(frozen=True, slots=True)
class MPCResult:
    """What :meth:`MPC.step` returns.

    Attributes
    ----------
    u
        Command, shape ``(n_arms, dim + 1)``: linear velocity then ω per arm.
    predicted
        Predicted states, shape ``(horizon + 1, n_arms, dim + 1)``; row 0 is the current state.
    waypoints
        The intermediate goal positions the MPC tracked, shape ``(n_arms, dim)``.
    status
        See :class:`MPCStatus`.
    min_clearance
        Smallest surface-to-surface distance over the predicted samples (arm–obstacle and
        arm–arm); ``inf`` when there is nothing to collide with.
    solve_time
        Wall-clock seconds spent in this call.
    iterations
        QP solves (``piqp``) or IPOPT iterations (``ipopt``) in this call.
    message
        Solver return status or the reason for a fallback.
    """

    u: FloatArray
    predicted: FloatArray
    waypoints: FloatArray
    status: MPCStatus
    min_clearance: float
    solve_time: float
    iterations: int
    message: str


def as_points(value: Sequence[float] | FloatArray, what: str) -> FloatArray:
    """Helper for tests/benchmarks: a float array, rejected when not finite."""
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise MPCInputError(f"{what} must be finite, got {value!r}")
    return arr
