"""Algorithm 1 of the thesis (§ 4.2.3): a waypoint around obstacles that cross the motion plane."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mpc._arrays import FloatArray
from mpc._geometry import capsule_distance
from mpc._segment import segment_closest
from mpc._types import Capsule, MPCInputError

__all__ = ["plan_waypoint"]


@functools.cache
def _unit_samples(dim: int, n: int) -> FloatArray:
    """``n`` unit directions spread uniformly on the circle (2D) or the sphere (3D)."""
    if dim == 2:
        ang = 2.0 * np.pi * np.arange(n) / n
        return np.stack([np.cos(ang), np.sin(ang)], axis=1)
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    rho = np.sqrt(1.0 - z * z)
    phi = np.pi * (1.0 + 5.0**0.5) * i
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def triangle_gaps(
    ends_a: FloatArray, ends_b: FloatArray, radii: FloatArray, p: FloatArray, q: FloatArray,
    r: FloatArray, edges: FloatArray | None = None,
) -> FloatArray:
    """Surface distances (K,) of K capsules to the triangle ``pqr`` (0 when they touch).

    The exact closed form, batched: zero when an axis pierces the triangle, else the least of
    the axis–edge distances and of the axis ends' distances to the triangle's face. Planar
    points are lifted to z = 0. ``edges`` (3, K), the axis distances to the edges pq, qr and
    rp, may be given when already computed. Tested against dense sampling and python-fcl's GJK
    on a one-face mesh (``tests/mpc/test_mpc_geometry.py``; a BVH build per call).
    """
    def lift(v: FloatArray) -> FloatArray:
        return v if v.shape[-1] == 3 else np.concatenate([v, np.zeros((*v.shape[:-1], 1))], -1)

    a, b = lift(ends_a), lift(ends_b)
    corners = lift(np.stack([p, q, r]))
    if edges is None:
        edges, _, _ = segment_closest(corners[:, None], corners[[1, 2, 0], None], a[None], b[None])
    best = edges.min(axis=0)  # (K,) axis–edge distances
    e0, e1 = corners[1] - corners[0], corners[2] - corners[0]
    x0, y0, z0 = e0.tolist()
    x1, y1, z1 = e1.tolist()
    n = np.array([y0 * z1 - z0 * y1, z0 * x1 - x0 * z1, x0 * y1 - y0 * x1])
    n /= math.sqrt(float(n @ n))
    d00, d01, d11 = float(e0 @ e0), float(e0 @ e1), float(e1 @ e1)
    denom = d00 * d11 - d01 * d01

    def inside(x: FloatArray) -> FloatArray:  # points (..., 3) on the plane: barycentric test
        v = x - corners[0]
        d20, d21 = v @ e0, v @ e1
        beta = (d11 * d20 - d01 * d21) / denom
        gamma = (d00 * d21 - d01 * d20) / denom
        return np.asarray((beta >= 0.0) & (gamma >= 0.0) & (beta + gamma <= 1.0))

    ends = np.stack([a, b])  # (2, K, 3)
    height = (ends - corners[0]) @ n  # (2, K) signed distances to the plane
    foot = ends - height[..., None] * n
    best = np.minimum(best, np.where(inside(foot), np.abs(height), np.inf).min(axis=0))
    crossing = height[0] * height[1] < 0
    t = height[0] / np.where(crossing, height[0] - height[1], 1.0)
    pierce = crossing & inside(a + t[:, None] * (b - a))
    return np.asarray(np.maximum(np.where(pierce, 0.0, best) - radii, 0.0), dtype=np.float64)


def plan_waypoint(
    tool: Capsule,
    goal: Sequence[float] | FloatArray,
    obstacles: Sequence[Capsule],
    *,
    d_s: float,
    margin: float = 0.002,
    samples: int = 16,
) -> FloatArray:
    """Waypoint for the tip of ``tool`` (trocar ``tool.a``, tip ``tool.b``) toward ``goal``.

    Algorithm 1 of the thesis: the motion region is the triangle trocar–tip–goal, which lies in
    the motion plane M of eq. 4.11. An obstacle whose capsule stays farther than
    ``tool.radius + d_s`` from it leaves the plane free. For every other obstacle, escape points
    are sampled on a sphere (circle, in 2D) of radius ``r_tool + r_obs + d_s + margin`` around
    the obstacle's end nearest to the tool; the one closest to the trocar (retraction is always
    feasible) is projected on M along the obstacle's axis. The waypoint is the inverse-distance
    weighted centroid of these local waypoints (eq. 4.12), or the trocar when that centroid is
    inside an obstacle. With no obstacle in the way the goal itself is returned.

    Parameters
    ----------
    tool
        The controlled tool's capsule, ``a`` its trocar and ``b`` its tip.
    goal
        Goal tip position.
    obstacles
        Obstacle capsules at their current poses (for a second arm: the first arm's capsule too —
        first come, first served).
    d_s, margin, samples
        Safety distance, extra clearance of escape points, escape points per obstacle.

    Returns
    -------
    numpy.ndarray
        The waypoint, shape ``(dim,)``.

    Examples
    --------
    >>> from mpc import Capsule, plan_waypoint
    >>> tool = Capsule((0.0, 0.1), (-0.03, 0.0), 0.0025)
    >>> wall = Capsule((0.0, -0.1), (0.0, 0.01), 0.004)
    >>> w = plan_waypoint(tool, (0.03, 0.0), [wall], d_s=0.003)
    >>> bool(w[1] > 0.01)  # passes above the obstacle's tip, toward the trocar
    True
    """
    dim = tool.dim
    g = np.asarray(goal, dtype=np.float64)
    if g.shape != (dim,) or not np.all(np.isfinite(g)):
        raise MPCInputError(f"goal must be a finite point with {dim} coordinates, got {goal!r}")
    if not np.isfinite(d_s) or d_s < 0 or not np.isfinite(margin) or margin < 0:
        raise MPCInputError(f"d_s and margin must be finite and >= 0, got {d_s!r}, {margin!r}")
    for obs in obstacles:
        if obs.dim != dim:
            raise MPCInputError(f"obstacle {obs!r} must have {dim} coordinates like the tool")
    if not obstacles:
        return g.copy()
    return waypoint_arrays(
        np.asarray(tool.a), np.asarray(tool.b), tool.radius, g,
        np.array([o.a for o in obstacles]), np.array([o.b for o in obstacles]),
        np.array([o.radius for o in obstacles]), d_s=d_s, margin=margin, samples=samples,
    )


def waypoint_arrays(
    trocar: FloatArray, tip: FloatArray, r_tool: float, g: FloatArray, ends_a: FloatArray,
    ends_b: FloatArray, radii: FloatArray, *, d_s: float, margin: float, samples: int,
) -> FloatArray:
    """:func:`plan_waypoint` on validated arrays (obstacle ends (n, dim), radii (n,))."""
    if radii.size == 0:
        return g.copy()
    plane = _MotionPlane.through(trocar, tip, g)
    dd = _batched_distances(plane, ends_a, ends_b)
    near = dd[0] - plane.ball - radii <= r_tool + d_s
    d_tool = dd[1] - radii - r_tool
    candidates = np.flatnonzero(near)
    clear_of_plane = _plane_clearances(plane, ends_a, ends_b, radii, candidates, edges=dd[4:])
    local: list[FloatArray] = []
    weights: list[float] = []
    for j, i in enumerate(candidates):
        if clear_of_plane[j] > r_tool + d_s:
            continue  # Algorithm 1, line 8: the motion plane is free of this obstacle
        end = ends_a[i] if dd[2][i] <= dd[3][i] else ends_b[i]
        rho = r_tool + float(radii[i]) + d_s + margin
        local.append(_escape_point(plane, end, ends_a[i], ends_b[i], rho=rho, margin=margin,
                                   samples=samples))
        weights.append(1.0 / max(float(d_tool[i]), 1e-6))
    if not local:
        return g.copy()
    beta = np.asarray(weights)
    w = (beta[:, None] * np.stack(local)).sum(axis=0) / beta.sum()  # eq. 4.12
    d_w, _, _ = segment_closest(w, w, ends_a, ends_b)
    if np.any(d_w < radii + r_tool):
        return trocar.copy()  # centroid inside an obstacle: retract to the trocar
    return np.asarray(w, dtype=np.float64)


@dataclass(frozen=True)
class _MotionPlane:
    """The triangle trocar–tip–goal that the tool sweeps, and what the planner needs of it."""

    trocar: FloatArray
    tip: FloatArray
    goal: FloatArray
    normal: FloatArray  # unit normal in 3-D; zeros in 2-D (the plane is the whole space)
    scale: float  # the longer of the two edges from the trocar
    degenerate: bool  # trocar, tip and goal (nearly) on one line
    corners: FloatArray  # (3, dim)
    centre: FloatArray
    ball: float  # radius of the ball around the centroid that holds the triangle

    @classmethod
    def through(cls, trocar: FloatArray, tip: FloatArray, goal: FloatArray) -> _MotionPlane:
        e1, e2 = tip - trocar, goal - trocar
        if trocar.shape[0] == 3:
            # (scalar cross product: np.cross costs more than the rest of the set-up here)
            x1, y1, z1 = e1.tolist()
            x2, y2, z2 = e2.tolist()
            cross = np.array([y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2])
            area = math.sqrt(float(cross @ cross))
            normal = cross / area if area > 1e-12 else np.zeros(3)
        else:
            area = abs(float(e1[0] * e2[1] - e1[1] * e2[0]))
            normal = np.zeros(2)
        scale = max(math.sqrt(float(e1 @ e1)), math.sqrt(float(e2 @ e2)), 1e-12)
        corners = np.stack([trocar, tip, goal])
        centre = corners.mean(axis=0)
        ball = float(np.sqrt(np.max(np.sum((corners - centre) ** 2, axis=1))))
        return cls(trocar=trocar, tip=tip, goal=goal, normal=normal, scale=scale,
                   degenerate=area < 1e-9 * scale * scale, corners=corners, centre=centre,
                   ball=ball)


def _batched_distances(plane: _MotionPlane, ends_a: FloatArray, ends_b: FloatArray) -> FloatArray:
    """Seven rows of distances per obstacle, from one batched closed-form call.

    Rows: centroid–obstacle (the pre-test), tool–obstacle (the weights of eq. 4.12), each
    obstacle end to the tool (line 5), and the triangle's three edges to each axis.
    """
    shape = (7, ends_a.shape[0], plane.trocar.shape[0])
    p1 = np.broadcast_to(plane.centre, shape).copy()
    q1 = p1.copy()
    p2 = np.empty(shape)
    q2 = np.empty(shape)
    p2[0], q2[0] = ends_a, ends_b
    p1[1], q1[1], p2[1], q2[1] = plane.trocar, plane.tip, ends_a, ends_b
    p1[2], q1[2], p2[2], q2[2] = ends_a, ends_a, plane.trocar, plane.tip
    p1[3], q1[3], p2[3], q2[3] = ends_b, ends_b, plane.trocar, plane.tip
    p1[4:], q1[4:] = plane.corners[:, None], plane.corners[[1, 2, 0], None]
    p2[4:], q2[4:] = ends_a, ends_b
    dd, _, _ = segment_closest(p1, q1, p2, q2)
    return np.asarray(dd, dtype=np.float64)


def _plane_clearances(
    plane: _MotionPlane, ends_a: FloatArray, ends_b: FloatArray, radii: FloatArray,
    candidates: npt.NDArray[np.intp], *, edges: FloatArray,
) -> list[float]:
    """Distance from each candidate obstacle to the swept triangle (to the tool's line when
    the triangle is degenerate)."""
    if not candidates.size:
        return []
    if not plane.degenerate:
        gaps = triangle_gaps(ends_a[candidates], ends_b[candidates], radii[candidates],
                             plane.trocar, plane.tip, plane.goal, edges=edges[:, candidates])
        return [float(x) for x in gaps]
    line = Capsule(tuple(plane.trocar.tolist()), tuple(plane.goal.tolist()), 0.0)
    return [max(capsule_distance(Capsule(tuple(ends_a[i].tolist()), tuple(ends_b[i].tolist()),
                                         float(radii[i])), line).distance, 0.0)
            for i in candidates]


def _escape_point(
    plane: _MotionPlane, end: FloatArray, o1: FloatArray, o2: FloatArray, *, rho: float,
    margin: float, samples: int,
) -> FloatArray:
    """Algorithm 1, lines 5–6 and 9: the escape point around obstacle end ``end``."""
    dim = plane.trocar.shape[0]
    cand = end + rho * _unit_samples(dim, samples)  # line 5
    if dim == 3 and not plane.degenerate:  # line 9: project on M along the obstacle axis
        axis = o2 - o1
        along = float(axis @ plane.normal)
        off = (cand - plane.trocar) @ plane.normal
        if abs(along) > 1e-9 * max(float(np.linalg.norm(axis)), 1e-12):
            cand = cand - (off / along)[:, None] * axis[None, :]
        else:
            cand = cand - off[:, None] * plane.normal[None, :]
    # line 6: the escape point closest to the trocar; among the projected points, those
    # that kept their clearance come first (an oblique obstacle can bring a projection
    # back inside it)
    dist_obs, _, _ = segment_closest(cand, cand, o1, o2)
    to_trocar = np.linalg.norm(cand - plane.trocar, axis=1)
    clear = dist_obs >= rho - margin - 1e-12
    best = int(np.argmin(np.where(clear, to_trocar, to_trocar + 1e3 * plane.scale)))
    return np.asarray(cand[best])
