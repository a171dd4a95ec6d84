"""The speed ball's inner zonotope: ``u = G w`` with ``|w_i| <= v`` implies ``|u| <= v``.

A zonotope is the image of a box, so the QP keeps the speed limit as bounds on ``w`` (which
interior-point solvers treat almost for free) instead of one inequality row per facet. Its
generators are spread evenly over the half circle (planar: a regular 2m-gon) or, in space, are
the axes of a regular solid: 3 (cube), 4 (cube diagonals: rhombic dodecahedron, 71% of the speed
reachable in the worst direction), 6 (icosahedron: rhombic triacontahedron, 85%) or 10
(dodecahedron: rhombic enneacontahedron, 92%).
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

from mpc._arrays import FloatArray

SPATIAL_GENERATORS = (3, 4, 6, 10)
"""Generator counts with a regular solid's axes in 3D (any count >= 2 is planar-valid)."""


def _axes(m: int) -> FloatArray:
    """Unit axes (3 × m) of the regular solid with ``m`` axes through opposite vertices."""
    phi = (1.0 + 5.0**0.5) / 2.0
    if m == 3:
        pts = np.eye(3)
    elif m == 4:
        pts = np.array([[1, 1, 1], [1, 1, -1], [1, -1, 1], [-1, 1, 1]], dtype=np.float64)
    elif m == 6:
        pts = np.array([[0, 1, phi], [0, 1, -phi], [1, phi, 0], [1, -phi, 0], [phi, 0, 1],
                        [-phi, 0, 1]])
    elif m == 10:
        ip = 1.0 / phi
        pts = np.array([[1, 1, 1], [1, 1, -1], [1, -1, 1], [-1, 1, 1], [0, ip, phi],
                        [0, ip, -phi], [ip, phi, 0], [ip, -phi, 0], [phi, 0, ip], [-phi, 0, ip]])
    else:
        raise ValueError(f"3D speed zonotopes have {SPATIAL_GENERATORS} generators, got {m}")
    return np.asarray((pts / np.linalg.norm(pts, axis=1)[:, None]).T, dtype=np.float64)


@functools.cache
def speed_zonotope(dim: int, generators: int) -> tuple[FloatArray, float, FloatArray]:
    """Generators ``G`` (dim × m), the efficiency ``eff`` and the unit farthest-vertex direction.

    ``G`` is scaled so that the farthest vertex of ``{G w : |w_i| <= 1}`` has norm exactly 1:
    with ``|w_i| <= v`` the speed never exceeds ``v``, it can reach ``eff * v`` in every
    direction, and ``v`` along the returned vertex direction. The controller rotates the
    zonotope so that this vertex points along the previous plan's motion.

    >>> g, eff, vertex = speed_zonotope(2, 3)   # a regular hexagon
    >>> round(eff, 4), g.shape
    (0.866, (2, 3))
    """
    m = generators
    if dim == 2:
        ang = np.pi * np.arange(m) / m
        raw = np.stack([np.cos(ang), np.sin(ang)], axis=0)
    else:
        raw = _axes(m)
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=m))).T  # (m, 2^m)
    vertices = raw @ signs
    norms = np.linalg.norm(vertices, axis=0)
    far = int(np.argmax(norms))
    radius = float(norms[far])
    g = raw / radius
    vertex = vertices[:, far] / radius
    # facet normals: perpendicular to one generator (2D) or to a pair of them (3D)
    if dim == 2:
        normals = np.stack([-g[1], g[0]], axis=1)
    else:
        normals = np.array(
            [np.cross(g[:, a], g[:, b]) for a, b in itertools.combinations(range(m), 2)]
        )
    normals = normals[np.linalg.norm(normals, axis=1) > 1e-12]
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    eff = float(np.min(np.abs(normals @ g).sum(axis=1)))
    return g, eff, vertex
