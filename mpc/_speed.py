"""Polytope inscribed in the speed ball: ``N @ u <= eff * vmax`` implies ``|u| <= vmax``."""

from __future__ import annotations

import functools
import itertools

import numpy as np

from mpc._types import FloatArray


@functools.cache
def speed_polytope(dim: int, facets: int) -> tuple[FloatArray, float, FloatArray]:
    """Unit facet normals ``N`` (facets × dim), the efficiency ``eff`` and a vertex direction.

    With rows ``N @ u <= eff * v`` the polytope's farthest vertex is at exactly ``|u| = v``, so the
    speed never exceeds ``v``; in every direction the speed ``eff * v`` is reachable, and along
    the returned unit vertex direction the full speed ``v`` is. The controller rotates the
    polytope so that this vertex points along the previous plan's motion.
    """
    if dim == 2:
        ang = 2.0 * np.pi * np.arange(facets) / facets
        normals = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        vertex = np.array([np.cos(np.pi / facets), np.sin(np.pi / facets)])
        return normals, float(np.cos(np.pi / facets)), vertex
    i = np.arange(facets) + 0.5
    z = 1.0 - 2.0 * i / facets
    rho = np.sqrt(1.0 - z * z)
    phi = np.pi * (1.0 + 5.0**0.5) * i
    normals = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
    # Farthest vertex of {N u <= 1}: enumerate facet triples, keep feasible intersections.
    worst = 0.0
    vertex = np.zeros(3)
    for tri in itertools.combinations(range(facets), 3):
        m = normals[list(tri)]
        if abs(np.linalg.det(m)) < 1e-9:
            continue
        v = np.linalg.solve(m, np.ones(3))
        if np.all(normals @ v <= 1.0 + 1e-9) and float(np.linalg.norm(v)) > worst:
            worst = float(np.linalg.norm(v))
            vertex = v / worst
    return normals, 1.0 / worst, vertex
