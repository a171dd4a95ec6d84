"""Capsule geometry: python-fcl against the exact closed-form segment distance."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("fcl")

from mpc import Capsule, MPCInputError, capsule_distance
from mpc._geometry import _as3, _capsule_object, _distance
from mpc._segment import segment_closest


def triangle_distance(capsule: Capsule, p: np.ndarray, q: np.ndarray, r: np.ndarray) -> float:
    """fcl's distance from a capsule to the triangle ``pqr``: the oracle for the closed form.

    fcl has no capsule–triangle primitive pair, so the triangle is a one-face mesh (GJK; it
    stops early, from above, by up to about 1e-3 of the scene size).
    """
    import fcl

    mesh = fcl.BVHModel()
    mesh.beginModel(3, 1)
    mesh.addSubModel(np.stack([_as3(p), _as3(q), _as3(r)]), np.array([[0, 1, 2]]))
    mesh.endModel()
    d, _, _ = _distance(_capsule_object(capsule), fcl.CollisionObject(mesh, fcl.Transform()))
    return max(d, 0.0)


def _brute(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> float:
    s = np.linspace(0.0, 1.0, 801)
    a = p1[None] + s[:, None] * (q1 - p1)[None]
    b = p2[None] + s[:, None] * (q2 - p2)[None]
    return float(np.min(np.linalg.norm(a[:, None] - b[None], axis=-1)))


def test_closed_form_matches_dense_sampling() -> None:
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(60, 4, 3))
    d, x1, x2 = segment_closest(pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3])
    for i in range(60):
        brute = _brute(*pts[i])
        assert d[i] <= brute + 1e-12  # the closed form is a true minimum ...
        assert brute - d[i] < 5e-3  # ... and the grid gets close to it
    assert np.allclose(np.linalg.norm(x1 - x2, axis=-1), d)


def test_closed_form_parallel_and_degenerate_segments() -> None:
    p = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    q = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # second segment is a point
    r = np.array([[0.5, 1.0, 0.0], [0.0, 2.0, 0.0]])
    s = np.array([[1.5, 1.0, 0.0], [0.0, 3.0, 0.0]])
    d, _, _ = segment_closest(p, q, r, s)
    assert d == pytest.approx([1.0, 2.0])


@pytest.mark.parametrize("dim", [2, 3])
def test_fcl_matches_closed_form_on_random_pairs_including_penetration(dim: int) -> None:
    rng = np.random.default_rng(dim)
    penetrating = 0
    for _ in range(400):
        e = rng.normal(scale=0.03, size=(4, dim))
        r1, r2 = rng.uniform(0.0, 0.02, size=2)
        a = Capsule(tuple(e[0]), tuple(e[1]), r1)
        b = Capsule(tuple(e[2]), tuple(e[3]), r2)
        exact, x1, x2 = segment_closest(e[0], e[1], e[2], e[3])
        want = float(exact) - r1 - r2
        got = capsule_distance(a, b)
        penetrating += want < 0
        assert got.distance == pytest.approx(want, abs=1e-9)
        if want > 1e-6:  # surface points on the axis-to-axis line (eq. 4.6-4.7)
            u = (x2 - x1) / np.linalg.norm(x2 - x1)
            assert np.allclose(got.point_a, x1 + r1 * u, atol=1e-7)
            assert np.allclose(got.point_b, x2 - r2 * u, atol=1e-7)
    assert penetrating > 40  # the check really covered overlapping capsules


def test_capsule_validation_and_dimension_mismatch() -> None:
    with pytest.raises(MPCInputError, match="radius"):
        Capsule((0.0, 0.0), (1.0, 0.0), -0.1)
    with pytest.raises(MPCInputError, match="finite"):
        Capsule((0.0, float("nan")), (1.0, 0.0), 0.1)
    with pytest.raises(MPCInputError, match="coordinates"):
        Capsule((0.0, 0.0), (1.0, 0.0, 0.0), 0.1)
    with pytest.raises(MPCInputError, match="same dimension"):
        capsule_distance(Capsule((0, 0), (1, 0), 0.1), Capsule((0, 0, 0), (1, 0, 0), 0.1))


def test_triangle_distance() -> None:
    tri = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    above = Capsule((0.2, 0.2, 1.0), (0.2, 0.2, 2.0), 0.1)
    piercing = Capsule((0.2, 0.2, -1.0), (0.2, 0.2, 1.0), 0.1)
    assert triangle_distance(above, *tri) == pytest.approx(0.9, abs=1e-6)
    assert triangle_distance(piercing, *tri) == 0.0
    flat = ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0))
    assert triangle_distance(Capsule((2.0, -1.0), (2.0, 1.0), 0.1), *flat) == pytest.approx(
        0.9, abs=1e-6
    )


@pytest.mark.parametrize("dim", [3, 2])
def test_closed_form_triangle_gaps_are_exact(dim: int) -> None:
    """Algorithm 1's plane test runs every step in closed form.

    Oracle: a dense sampling of segment and triangle, whose least distance bounds the true one
    from above by the sampling step. fcl's GJK on a one-face mesh agrees only to about 1e-3
    (it stops early, from above), so it is checked loosely and on the zero cases.
    """
    from mpc._waypoints import triangle_gaps

    rng = np.random.default_rng(dim)
    u = np.linspace(0.0, 1.0, 81)
    uu, vv = np.meshgrid(u, u)
    inside = uu + vv <= 1.0
    bary_u, bary_v = uu[inside][:, None], vv[inside][:, None]
    along = np.linspace(0.0, 1.0, 201)[:, None]
    zeros = near = 0
    for _ in range(40):
        p, q, r = rng.uniform(-1.0, 1.0, size=(3, dim))
        a = rng.uniform(-1.5, 1.5, size=(4, dim))
        b = a + rng.normal(scale=0.7, size=(4, dim))
        radii = rng.uniform(0.0, 0.3, size=4)
        got = triangle_gaps(a, b, radii, p, q, r)
        tri = p + bary_u * (q - p) + bary_v * (r - p)
        step = max(np.linalg.norm(q - p), np.linalg.norm(r - p)) / 80 * 2**0.5
        for i in range(4):
            seg = a[i] + along * (b[i] - a[i])
            sampled = np.sqrt(np.min(np.sum((seg[:, None] - tri[None]) ** 2, axis=2)))
            upper = max(sampled - radii[i], 0.0)
            assert got[i] <= upper + 1e-9  # never above a witnessed pair
            assert upper - got[i] <= step + np.linalg.norm(b[i] - a[i]) / 400 + 1e-9
            gjk = triangle_distance(Capsule(tuple(a[i]), tuple(b[i]), float(radii[i])), p, q, r)
            assert abs(gjk - got[i]) < 2e-3
            if gjk == 0.0:
                assert got[i] == 0.0
                zeros += 1
            near += int(0.0 < got[i] < 0.05)
    assert zeros >= 3 and near >= 1  # piercing and grazing cases were exercised
