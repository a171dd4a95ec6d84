"""Capsule geometry through python-fcl (the only module that imports ``fcl``, lazily).

Every query builds fresh ``fcl`` objects and a fresh ``DistanceResult``; signed distance is left
off (it is approximate for capsules). fcl's capsule–capsule routine returns the exact
``axis distance − r1 − r2``, negative when the capsules overlap. Planar points get ``z = 0``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np

from mpc._arrays import FloatArray
from mpc._types import Capsule, MissingExtraError, MPCInputError

__all__ = ["CapsuleDistance", "capsule_distance"]

_FCL: ModuleType | None = None


def _fcl() -> ModuleType:
    global _FCL
    if _FCL is None:
        try:
            import fcl
        except ImportError as exc:  # pragma: no cover - exercised only without the extra
            raise MissingExtraError("mpc geometry needs python-fcl", "mpc") from exc
        _FCL = fcl
    return _FCL


class CapsuleDistance(NamedTuple):
    """Result of :func:`capsule_distance`.

    ``distance`` is the surface-to-surface distance (negative: overlap depth along the axes'
    closest points); ``point_a``/``point_b`` are the closest points on the two surfaces
    (eq. 4.6–4.7), with the dimension of the inputs.
    """

    distance: float
    point_a: FloatArray
    point_b: FloatArray


def _as3(p: Sequence[float] | FloatArray) -> FloatArray:
    v = np.zeros(3)
    arr = np.asarray(p, dtype=np.float64)
    v[: arr.shape[0]] = arr
    return v


def _rotation_z_to(u: FloatArray) -> FloatArray:
    """Rotation matrix taking the z axis to the unit vector ``u`` (Rodrigues, scalar math)."""
    ux, uy, uz = float(u[0]), float(u[1]), float(u[2])
    # v = z × u = (-uy, ux, 0); c = uz
    s2 = ux * ux + uy * uy
    if s2 < 1e-24:
        return np.eye(3) if uz > 0 else np.diag([1.0, -1.0, -1.0])
    f = (1.0 - uz) / s2
    return np.array([
        [1.0 - f * ux * ux, -f * ux * uy, ux],
        [-f * ux * uy, 1.0 - f * uy * uy, uy],
        [-ux, -uy, 1.0 - f * s2],
    ])


def _capsule_object(c: Capsule) -> Any:
    fcl = _fcl()
    a, b = _as3(c.a), _as3(c.b)
    axis = b - a
    length = math.sqrt(float(axis @ axis))
    if length < 1e-12:
        return fcl.CollisionObject(fcl.Sphere(max(c.radius, 1e-12)), fcl.Transform(a))
    rot = _rotation_z_to(axis / length)
    return fcl.CollisionObject(fcl.Capsule(c.radius, length), fcl.Transform(rot, 0.5 * (a + b)))


def _distance(o1: Any, o2: Any) -> tuple[float, FloatArray, FloatArray]:
    fcl = _fcl()
    request = fcl.DistanceRequest(enable_nearest_points=True)
    result = fcl.DistanceResult()
    d = float(fcl.distance(o1, o2, request, result))
    p1, p2 = result.nearest_points
    return d, np.asarray(p1, dtype=np.float64), np.asarray(p2, dtype=np.float64)


def capsule_distance(a: Capsule, b: Capsule) -> CapsuleDistance:
    """Surface distance and closest points of two capsules, computed by python-fcl.

    >>> from mpc import Capsule, capsule_distance
    >>> a = Capsule((0, 0), (0, 1), 0.1)
    >>> b = Capsule((1, 0), (1, 1), 0.2)
    >>> round(capsule_distance(a, b).distance, 9)
    0.7
    """
    if a.dim != b.dim:
        raise MPCInputError(f"capsules must have the same dimension, got {a.dim} and {b.dim}")
    d, p1, p2 = _distance(_capsule_object(a), _capsule_object(b))
    return CapsuleDistance(d, p1[: a.dim], p2[: a.dim])
