"""The speed zonotope: inside the ball, tight at its far vertex, efficiency as stated."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mpc._speed import SPATIAL_GENERATORS, speed_zonotope


@pytest.mark.parametrize(
    ("dim", "count"), [(2, m) for m in range(2, 9)] + [(3, m) for m in SPATIAL_GENERATORS]
)
def test_zonotope_lies_in_the_unit_ball_and_reaches_it(dim: int, count: int) -> None:
    g, eff, vertex = speed_zonotope(dim, count)
    assert g.shape == (dim, count)
    corners = g @ np.array(list(itertools.product((-1.0, 1.0), repeat=count))).T
    norms = np.linalg.norm(corners, axis=0)
    assert norms.max() == pytest.approx(1.0, abs=1e-12)  # never above the speed limit
    assert np.linalg.norm(vertex) == pytest.approx(1.0)
    assert np.min(np.linalg.norm(corners.T - vertex, axis=1)) < 1e-12  # the vertex is a corner
    # every direction gets at least eff: the support function min over many directions
    rng = np.random.default_rng(count)
    d = rng.normal(size=(20000, dim))
    d /= np.linalg.norm(d, axis=1)[:, None]
    support = np.abs(d @ g).sum(axis=1)
    assert support.min() >= eff - 1e-12
    assert support.min() <= eff + 0.02  # and eff is the inradius, not a loose bound


def test_spatial_efficiencies() -> None:
    effs = [speed_zonotope(3, m)[1] for m in SPATIAL_GENERATORS]
    assert effs == pytest.approx([3**-0.5, 2**-0.5, 0.8507, 0.9129], abs=1e-3)
    assert speed_zonotope(2, 3)[1] == pytest.approx(np.cos(np.pi / 6))


@pytest.mark.parametrize("dim", [2, 3])
def test_rotations_turn_the_far_vertex_along_the_motion(dim: int) -> None:
    from mpc._controller import _rotations

    _, _, vertex = speed_zonotope(dim, 3)
    rng = np.random.default_rng(dim)
    dirs = rng.normal(size=(50, dim))
    dirs[0] = -vertex * 2.0  # the half turn
    dirs[1] = 0.0  # no motion: identity
    dirs[2] = vertex * 1e-3
    rot = _rotations(vertex, dirs)
    eye = np.eye(dim)
    assert np.allclose(rot @ np.swapaxes(rot, 1, 2), eye, atol=1e-12)
    assert np.allclose(np.linalg.det(rot), 1.0)
    unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True).clip(1e-300)
    moved = rot @ vertex
    assert np.allclose(moved[[0, *range(2, 50)]], unit[[0, *range(2, 50)]], atol=1e-12)
    assert np.allclose(rot[1], eye)
