"""Algorithm 1 (thesis § 4.2.3): waypoints around obstacles crossing the motion plane."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("fcl")

from mpc import Capsule, MPCInputError, plan_waypoint

TROCAR2 = (0.0, 0.1)


def test_free_plane_returns_the_goal() -> None:
    tool = Capsule(TROCAR2, (-0.03, 0.0), 0.0025)
    far = Capsule((0.0, -0.1), (0.0, -0.05), 0.004)  # well below the motion triangle
    w = plan_waypoint(tool, (0.03, 0.0), [far], d_s=0.003)
    assert np.array_equal(w, [0.03, 0.0])
    assert np.array_equal(plan_waypoint(tool, (0.03, 0.0), [], d_s=0.003), [0.03, 0.0])


def test_blocking_obstacle_gives_escape_point_toward_the_trocar() -> None:
    tool = Capsule(TROCAR2, (-0.03, 0.0), 0.0025)
    wall = Capsule((0.0, -0.1), (0.0, 0.01), 0.004)
    w = plan_waypoint(tool, (0.03, 0.0), [wall], d_s=0.003, margin=0.002)
    rho = 0.0025 + 0.004 + 0.003 + 0.002
    # on the escape circle around the wall's tip, at its point closest to the trocar
    assert np.linalg.norm(w - np.array([0.0, 0.01])) == pytest.approx(rho, rel=1e-9)
    assert w[1] == pytest.approx(0.01 + rho, abs=2e-4)


def test_inverse_distance_centroid_of_two_obstacles() -> None:
    tool = Capsule(TROCAR2, (-0.04, 0.0), 0.0025)
    near = Capsule((-0.02, -0.1), (-0.02, 0.005), 0.004)
    far = Capsule((0.02, -0.1), (0.02, 0.01), 0.004)
    w_near = plan_waypoint(tool, (0.04, 0.0), [near], d_s=0.003)
    w_far = plan_waypoint(tool, (0.04, 0.0), [far], d_s=0.003)
    w = plan_waypoint(tool, (0.04, 0.0), [near, far], d_s=0.003)
    # between the two local waypoints, closer to the one of the nearer obstacle
    t = np.dot(w - w_near, w_far - w_near) / np.dot(w_far - w_near, w_far - w_near)
    assert 0.0 < t < 0.5
    assert np.linalg.norm(w - (w_near + t * (w_far - w_near))) < 1e-9


def test_centroid_inside_an_obstacle_falls_back_to_the_trocar() -> None:
    tool = Capsule(TROCAR2, (-0.04, 0.0), 0.0025)
    left = Capsule((-0.02, -0.1), (-0.02, 0.005), 0.004)
    right = Capsule((0.02, -0.1), (0.02, 0.005), 0.004)
    w2 = plan_waypoint(tool, (0.04, 0.0), [left, right], d_s=0.003, margin=0.0)
    assert not np.array_equal(w2, np.asarray(TROCAR2))
    # a small obstacle sitting on that centroid: its own escape point moves the centroid by
    # less than its radius, so the centroid is inside it and the planner retracts
    blob = Capsule(tuple(w2), tuple(w2), 0.004)
    w3 = plan_waypoint(tool, (0.04, 0.0), [left, right, blob], d_s=0.003, margin=0.0)
    assert np.array_equal(w3, np.asarray(TROCAR2))


def test_3d_waypoint_lies_on_the_motion_plane() -> None:
    trocar = np.array([0.06, 0.0, 0.1])
    tip, goal = np.array([0.03, -0.03, 0.0]), np.array([0.03, 0.03, 0.0])
    tool = Capsule(tuple(trocar), tuple(tip), 0.0025)
    obstacle = Capsule((0.03, 0.02, -0.08), (0.03, 0.0, 0.004), 0.004)
    w = plan_waypoint(tool, goal, [obstacle], d_s=0.003)
    normal = np.cross(tip - trocar, goal - trocar)
    assert abs(np.dot(w - trocar, normal / np.linalg.norm(normal))) < 1e-12
    assert w[2] > 0.004  # over the obstacle's tip
    from mpc._segment import segment_closest

    d, _, _ = segment_closest(w, w, np.asarray(obstacle.a), np.asarray(obstacle.b))
    assert float(d) >= 0.0025 + 0.004 + 0.003


def test_bad_goal_raises() -> None:
    tool = Capsule(TROCAR2, (-0.03, 0.0), 0.0025)
    with pytest.raises(MPCInputError, match="goal"):
        plan_waypoint(tool, (0.03, np.nan), [], d_s=0.003)
    with pytest.raises(MPCInputError, match="d_s"):
        plan_waypoint(tool, (0.03, 0.0), [], d_s=-1.0)
