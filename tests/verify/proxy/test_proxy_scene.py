"""The pymunk scene: velocity-driven tools through trocars, exact distances, and the thesis
Fig. 4.7-like closed loop (two arms, two obstacles, one intercepting, a confidence drop)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pymunk")
pytest.importorskip("casadi")

from mpc import MPC, Capsule, MPCConfig, Obstacle, segment_distance
from verify.proxy.scene import PickAndPlace, Scene


def _brute(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> float:
    s = np.linspace(0.0, 1.0, 401)
    a = p0[None] + s[:, None] * (p1 - p0)[None]
    b = q0[None] + s[:, None] * (q1 - q0)[None]
    return float(np.min(np.linalg.norm(a[:, None] - b[None], axis=-1)))


def test_segment_distance_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(-1.0, 1.0, size=(200, 4, 2))
    pts[:10, 1] = pts[:10, 0]  # degenerate segments (points)
    pts[5:15, 3] = pts[5:15, 2]  # degenerate second segments (one or both)
    pts[15:25, 3] = pts[15:25, 2] + 0.3 * (pts[15:25, 1] - pts[15:25, 0])  # parallel
    got = segment_distance(pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3])
    want = np.array([_brute(*p) for p in pts])
    assert got.shape == (200,)
    # the brute force samples, so it can only be larger, by at most a sampling step
    assert np.all(got <= want + 1e-12)
    assert np.all(want - got < 6e-3)
    # the scene's clearance is the same closed form, minus both radii
    sc = Scene()
    sc.add_tool("a", trocar=tuple(pts[0, 0]), tip=tuple(pts[0, 1]), radius=0.0)
    sc.add_tool("b", trocar=tuple(pts[0, 2]), tip=tuple(pts[0, 3]), radius=0.0)
    assert sc.clearance("a", "b") == pytest.approx(float(got[0]), abs=1e-12)


def test_tools_are_driven_by_velocity_through_their_trocars() -> None:
    scene = Scene()
    scene.add_tool("a", trocar=(0.05, 0.10), tip=(0.04, 0.0), radius=0.0025)
    scene.set_velocity("a", (-0.02, 0.01))
    for _ in range(150):
        scene.step(0.01)
    np.testing.assert_allclose(scene.tip("a"), (0.04 - 0.03, 0.015), atol=1e-9)
    np.testing.assert_allclose(scene.velocity("a"), (-0.02, 0.01), atol=1e-12)
    top, tip, radius = scene.shaft("a")
    np.testing.assert_allclose(top, (0.05, 0.10), atol=1e-9)  # the shaft still meets the trocar
    np.testing.assert_allclose(tip, scene.tip("a"), atol=1e-12)
    assert radius == 0.0025


def test_pymunk_queries_agree_with_the_exact_distance() -> None:
    scene = Scene()
    scene.add_tool("a", trocar=(0.05, 0.10), tip=(0.01, 0.0), radius=0.0025)
    scene.add_tool("b", trocar=(-0.05, 0.10), tip=(-0.01, 0.0), radius=0.0025)
    scene.set_velocity("a", (-0.01, 0.0))
    gaps = []
    for _ in range(300):
        scene.step(0.01)
        gaps.append((scene.clearance("a", "b"), scene.overlapping("a", "b")))
    # pymunk's shape query sees the capsules touch exactly when the exact clearance is < 0
    assert any(c < 0 for c, _ in gaps) and any(c > 0 for c, _ in gaps)
    for c, touching in gaps:
        if abs(c) > 1e-6:
            assert touching == (c < 0)
    # a point query on a reindexed shaft gives the distance to its surface
    top, tip, r = scene.shaft("a")
    probe = tip + np.array([0.0, -0.01])
    body_shape = scene._tools["a"][1]
    want = float(segment_distance(top, tip, probe, probe)) - r
    assert scene.point_distance(body_shape, probe) == pytest.approx(want, abs=1e-9)


def test_grasp_attaches_within_reach_and_release_drops_the_ring() -> None:
    world = PickAndPlace()
    world.grip(world.AS, True)  # far from the ring: a missed grasp
    assert world.holder is None and world.missed_grasps[world.AS] == 1
    world.grip(world.AS, False)
    goal = world.goal_position("ring")
    assert goal is not None
    tip = world.scene.tip(world.AS)
    world.scene.set_velocity(world.AS, (goal - tip) / 2.0)
    for _ in range(200):
        world.step(0.01)
    assert world.at_goal("ring")
    world.grip(world.AS, True)
    assert world.holder == world.AS
    world.scene.set_velocity(world.AS, (0.0, 0.01))
    for _ in range(100):
        world.step(0.01)
    np.testing.assert_allclose(world.ring, world.scene.tip(world.AS) - (0.006, 0.0), atol=2e-3)
    offset = world.ring - world.scene.tip(world.AS)
    world.step(0.01)
    np.testing.assert_allclose(world.ring - world.scene.tip(world.AS), offset, atol=1e-15)
    world.grip(world.AS, False)
    held_at = world.ring.copy()
    for _ in range(100):
        world.step(0.01)
    np.testing.assert_allclose(world.ring, held_at)  # dropped where it was
    assert world.ring_target() is None


def test_fig_4_7_like_two_arms_two_obstacles_in_pymunk() -> None:
    """Two arms cross two obstacle capsules, one of which moves to intercept arm 2; alpha
    drops mid-run. In pymunk at 100 Hz with the MPC at 10 Hz: goals reached, the clearance
    never below d_s (at the samples and at 5 sub-samples of every physics step), the speed
    never above alpha * u_max."""
    cfg = MPCConfig(trocars=((0.05, 0.10), (-0.05, 0.10)), dt=0.1, horizon=20, u_max=0.03,
                    d_s=0.003, tool_radius=0.0025)
    ctrl = MPC(cfg)
    scene = Scene()
    starts = [(0.04, 0.0), (-0.04, 0.0)]
    goals_a = np.array([[0.006, 0.0, 0.4], [-0.006, 0.005, -0.4]])
    goals_b = np.array([[0.035, 0.02, 0.0], [-0.03, 0.025, 0.0]])
    for k, (tro, tip) in enumerate(zip(cfg.trocars, starts, strict=True)):
        scene.add_tool(f"arm{k}", trocar=tro, tip=tip, radius=cfg.tool_radius)
    obstacles = [((0.02, -0.10), (0.02, 0.01), (0.0, 0.0)),
                 ((-0.02, -0.10), (-0.02, 0.005), (-0.002, 0.0))]  # moves toward arm 1
    for k, (a, b, _v) in enumerate(obstacles):
        scene.add_tool(f"obs{k}", trocar=a, tip=b, radius=0.004)
        scene.set_velocity(f"obs{k}", _v)
    theta = np.zeros(2)
    pairs = [("arm0", "arm1"), ("arm0", "obs0"), ("arm0", "obs1"), ("arm1", "obs0"),
             ("arm1", "obs1")]
    worst_sampled, worst_between, ratio = math.inf, math.inf, 0.0
    reached = [False, False]
    for step in range(160):
        alpha = 1.0 if step < 40 else (0.5 if step < 90 else 0.8)
        goals = goals_a if step < 70 else goals_b
        tips = np.array([scene.tip("arm0"), scene.tip("arm1")])
        obs = [
            Obstacle(Capsule(a, tuple(scene.tip(f"obs{k}")), 0.004), velocity_a=(0.0, 0.0),
                     velocity_b=v)
            for k, (a, _b, v) in enumerate(obstacles)
        ]
        x = np.column_stack([tips, theta])
        res = ctrl.step(x, goals, alpha, obs)
        assert res.status.ok, res.message
        for k in range(2):
            scene.set_velocity(f"arm{k}", res.u[k, :2])
            ratio = max(ratio, float(np.linalg.norm(res.u[k, :2])) / (alpha * cfg.u_max))
        theta = theta + 0.1 * res.u[:, 2]
        worst_sampled = min(worst_sampled, *(scene.clearance(p, q) for p, q in pairs))
        before = np.array([scene.tip(n) for n in ("arm0", "arm1", "obs0", "obs1")])
        for _ in range(10):
            scene.step(0.01)
            after = np.array([scene.tip(n) for n in ("arm0", "arm1", "obs0", "obs1")])
            tro = np.array([*cfg.trocars, obstacles[0][0], obstacles[1][0]])
            rad = np.array([cfg.tool_radius, cfg.tool_radius, 0.004, 0.004])
            for f in np.linspace(0.0, 1.0, 5):
                tp = (1 - f) * before + f * after
                for p, q in pairs:
                    i, j = (["arm0", "arm1", "obs0", "obs1"].index(n) for n in (p, q))
                    d = float(segment_distance(tro[i], tp[i], tro[j], tp[j])) - rad[i] - rad[j]
                    worst_between = min(worst_between, d)
            before = after
            v = np.array([np.linalg.norm(scene.velocity(f"arm{k}")) for k in range(2)])
            ratio = max(ratio, float(np.max(v)) / (alpha * cfg.u_max))
        if step == 69:
            reached = [bool(np.linalg.norm(scene.tip(f"arm{k}") - goals_a[k, :2]) < 1e-3)
                       for k in range(2)]
    final = [float(np.linalg.norm(scene.tip(f"arm{k}") - goals_b[k, :2])) for k in range(2)]
    assert reached == [True, True], "the first goals are reached before they switch"
    assert max(final) < 1e-3
    assert worst_sampled >= cfg.d_s - 1e-7
    assert worst_between >= cfg.d_s - 1e-7
    assert ratio <= 1.0 + 1e-9
    # the interceptor really came close: the test exercises the constraint
    assert worst_between < cfg.d_s + 0.004
