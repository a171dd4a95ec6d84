"""Exact closed-form segment–segment distance (Ericson, *Real-Time Collision Detection* 5.1.9).

Written once over a tiny array namespace so that the same formula runs batched in numpy (the
linearisation in the QP controller, tests) and symbolically in CasADi (the IPOPT reference).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mpc._arrays import FloatArray

_EPS = 1e-12


def closest_params(p1: Any, q1: Any, p2: Any, q2: Any, ops: Any = np) -> tuple[Any, Any]:
    """Parameters ``s, t`` in [0, 1] of the closest points ``p1 + s(q1-p1)``, ``p2 + t(q2-p2)``.

    Arrays are ``(..., dim)`` in numpy; in CasADi pass column vectors and ``ops`` a namespace
    with ``dot, clip, where, maximum`` (see :func:`mpc._solvers.casadi_ops`).
    """
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = ops.maximum(ops.dot(d1, d1), _EPS)
    e = ops.maximum(ops.dot(d2, d2), _EPS)
    b = ops.dot(d1, d2)
    c = ops.dot(d1, r)
    f = ops.dot(d2, r)
    denom = a * e - b * b
    s0 = ops.where(denom > 1e-12 * a * e, ops.clip((b * f - c * e) / ops.maximum(denom, _EPS)), 0.0)
    t = ops.clip((b * s0 + f) / e)
    s = ops.clip((b * t - c) / a)
    return s, t


class _NumpyOps:
    @staticmethod
    def dot(x: FloatArray, y: FloatArray) -> FloatArray:
        return np.asarray(np.vecdot(x, y), dtype=np.float64)

    @staticmethod
    def clip(x: FloatArray) -> FloatArray:
        return np.minimum(np.maximum(x, 0.0), 1.0)

    where = staticmethod(np.where)
    maximum = staticmethod(np.maximum)


NUMPY_OPS = _NumpyOps()


def segment_closest(
    p1: FloatArray, q1: FloatArray, p2: FloatArray, q2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Batched closest points: returns ``(distance, x1, x2)`` for ``(..., dim)`` end points."""
    s, t = closest_params(p1, q1, p2, q2, NUMPY_OPS)
    x1 = p1 + s[..., None] * (q1 - p1)
    x2 = p2 + t[..., None] * (q2 - p2)
    diff = x1 - x2
    return np.sqrt(np.vecdot(diff, diff)), x1, x2
