"""Closed-loop behaviour: the thesis's Fig. 4.7/4.8 experiments and the issue's bars as tests.

Every run is deterministic (fixed scene, exact kinematic plant). No timing is asserted here;
see ``bench/mpc_bench.py``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("fcl")

from mpc import MPC, Capsule, MPCConfig, MPCStatus, Obstacle
from mpc._scenario import Trace, simulate, thesis_scenario

D_S = 0.003
U_MAX = 0.03
TOL = 1e-9


def _run(**kwargs: object) -> Trace:
    sc = thesis_scenario(**kwargs)  # type: ignore[arg-type]
    return simulate(MPC(sc.config), sc)


@pytest.fixture(scope="module")
def static() -> Trace:  # Fig. 4.7
    return _run(moving=False)


@pytest.fixture(scope="module")
def moving() -> Trace:  # Fig. 4.8
    return _run(moving=True)


@pytest.mark.parametrize("name", ["static", "moving"])
def test_fig_4_7_4_8_safe_and_reaching(name: str, request: pytest.FixtureRequest) -> None:
    tr: Trace = request.getfixturevalue(name)
    assert all(r.status.ok for r in tr.results)
    assert tr.clearance_sampled >= D_S - TOL
    assert tr.clearance_between >= D_S - TOL
    assert tr.speed_ratio <= 1.0 + TOL
    assert np.all(tr.goal_error < 1e-4)  # both (switched) goals reached
    goal_a = thesis_scenario().goals(0)[:, :3]
    assert np.all(np.linalg.norm(tr.states[69, :, :3] - goal_a, axis=1) < 1e-4)
    # the obstacles block the straight paths: the first waypoints are detours
    assert np.all(np.linalg.norm(tr.results[0].waypoints - goal_a, axis=1) > 0.01)
    assert min(r.min_clearance for r in tr.results) >= D_S - TOL


def test_moving_obstacles_change_the_plan(static: Trace, moving: Trace) -> None:
    assert np.max(np.abs(static.states - moving.states)) > 1e-3


def test_confidence_drop_scales_the_speed(moving: Trace) -> None:
    speeds = np.array([np.linalg.norm(r.u[:, :3], axis=1).max() for r in moving.results])
    assert speeds[:40].max() > 0.99 * U_MAX  # full confidence: full speed (norm, not box)
    assert speeds[70:90].max() <= 0.5 * U_MAX + TOL  # alpha 0.5 while heading to goals B
    assert speeds[70:90].max() > 0.45 * U_MAX
    assert 0.5 * U_MAX < speeds[90:].max() <= 0.8 * U_MAX + TOL
    omegas = np.array([np.abs(r.u[:, 3]).max() for r in moving.results])
    assert omegas[:40].max() == pytest.approx(0.5) and omegas[70:90].max() <= 0.25 + TOL


def test_two_arms_with_the_same_goal_meet_at_the_closest_free_configuration() -> None:
    tr = _run(same_goal=True, steps=80)
    assert all(r.status.ok for r in tr.results)
    assert tr.clearance_between >= D_S - TOL
    assert tr.arm_arm[-1] == pytest.approx(D_S, abs=2e-6)  # touching the safety margin
    assert np.all(tr.goal_error > 1e-3)  # neither can sit on the goal ...
    assert np.all(tr.goal_error < 0.008)  # ... both stop next to it
    last = tr.states[-1, :, :3]
    assert np.max(np.abs(tr.states[-5, :, :3] - last)) < 1e-6  # converged


def test_swept_constraints_close_the_gap_between_samples() -> None:
    """Without waypoints the arms graze the obstacles; sample-only rows cut the corners."""

    def run(swept: bool) -> Trace:
        sc = thesis_scenario(swept=swept)
        cfg = dataclasses.replace(sc.config, use_waypoints=False)
        return simulate(MPC(cfg), dataclasses.replace(sc, config=cfg))

    swept, sampled = run(True), run(False)
    assert swept.clearance_between >= D_S - TOL
    assert swept.clearance_sampled < D_S + 5e-4  # the constraint was active
    assert sampled.clearance_sampled >= D_S - 1e-6
    assert sampled.clearance_between < D_S - 1e-5  # the baseline dips between samples


def test_matches_the_ipopt_reference_closed_loop(moving: Trace) -> None:
    ref = _run(moving=True, solver="ipopt")
    assert all(r.status.ok for r in ref.results)
    assert ref.clearance_between >= D_S - 1e-6 and ref.speed_ratio <= 1.0 + 1e-6
    assert np.all(ref.goal_error < 1e-4)
    assert np.max(np.abs(ref.states[-1] - moving.states[-1])) < 1e-6  # same outcome
    # similar paths: the default cube zonotope lets 58% of the speed through right after a
    # turn (IPOPT has the exact ball), so the arms lag the reference by up to 12 mm for a few
    # steps; six generators (85%) halve that
    assert np.max(np.abs(ref.states - moving.states)) < 0.015
    sc = thesis_scenario(moving=True)
    fine = dataclasses.replace(sc.config, speed_generators=6)
    closer = simulate(MPC(fine), dataclasses.replace(sc, config=fine))
    assert np.max(np.abs(ref.states[-1] - closer.states[-1])) < 1e-6
    assert np.max(np.abs(ref.states - closer.states)) < 0.007


def test_planar_form() -> None:
    tr = _run(dim=2)
    assert tr.states.shape[2] == 3
    assert all(r.status.ok for r in tr.results)
    assert tr.clearance_between >= D_S - TOL
    assert tr.speed_ratio <= 1.0 + TOL
    goal_a = thesis_scenario(dim=2).goals(0)[:, :2]
    assert np.all(np.linalg.norm(tr.states[69, :, :2] - goal_a, axis=1) < 1e-4)
    assert np.all(tr.goal_error < 1e-4)


def test_free_diagonal_motion_reaches_but_never_exceeds_the_norm_limit() -> None:
    ctrl = MPC(MPCConfig(trocars=((0.0, 0.0, 0.1),), horizon=10))
    x = np.array([0.0, 0.0, 0.0, 0.0])
    speeds = []
    for alpha in (1.0, 1.0, 1.0, 0.6, 0.6, 0.6):
        res = ctrl.step(x, [0.05, 0.05, 0.05, 0.0], alpha)
        speed = float(np.linalg.norm(res.u[0, :3]))
        assert speed <= alpha * U_MAX + TOL
        speeds.append(speed / alpha)
        x = x + 0.1 * res.u[0]
    # the polytope never lets less than speed_efficiency through, and once aligned with the
    # motion (at once after the alpha jump's second QP) it reaches the full norm limit
    assert min(speeds) >= ctrl.config.speed_efficiency * U_MAX - TOL
    assert min(speeds[3:]) > 0.999 * U_MAX  # a per-axis box would have allowed 1.73x


class _Boom(RuntimeError):
    pass


def test_solver_failure_falls_back_and_the_next_call_recovers(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import mpc._solvers as solvers

    ctrl = MPC(MPCConfig(trocars=((0.0, 0.12),), horizon=8))
    x, goal = [-0.02, 0.0, 0.0], [0.02, 0.0, 0.0]
    assert ctrl.step(x, goal, 1.0).status is MPCStatus.SOLVED

    def boom(*args: object) -> object:
        raise _Boom("solver crashed")

    monkeypatch.setattr(solvers.SparseQP, "solve", boom)
    res = ctrl.step(x, goal, 1.0)
    assert res.status is MPCStatus.FALLBACK_STOP and "solver crashed" in res.message
    assert np.allclose(res.u, 0.0)
    monkeypatch.undo()
    res = ctrl.step(x, goal, 1.0)
    assert res.status is MPCStatus.SOLVED and res.u[0, 0] > 0


def test_obstacle_pushing_into_the_tool_makes_it_retract() -> None:
    trocar = (0.0, 0.1)
    ctrl = MPC(MPCConfig(trocars=(trocar,), horizon=8))
    tip = np.array([0.0, 0.0])
    # an obstacle already inside the safety margin, closing in faster than the arm can leave
    pusher = Obstacle(
        Capsule((0.05, 0.02), (0.0085, 0.02), 0.004),
        velocity_a=(-0.1, 0.0), velocity_b=(-0.1, 0.0),
    )
    res = ctrl.step([*tip, 0.0], [0.02, 0.0, 0.0], 0.5, [pusher])
    assert res.status in (MPCStatus.FALLBACK_RETRACT, MPCStatus.FALLBACK_STOP)
    if res.status is MPCStatus.FALLBACK_RETRACT:
        direction = np.asarray(trocar) - tip
        assert np.allclose(res.u[0, :2] / np.linalg.norm(res.u[0, :2]),
                           direction / np.linalg.norm(direction))
    assert np.linalg.norm(res.u[0, :2]) <= 0.5 * U_MAX + TOL
    res = ctrl.step([*tip, 0.0], [0.02, 0.0, 0.0], 0.5, [])  # obstacle gone: solves again
    assert res.status is MPCStatus.SOLVED


def test_same_goal_end_state_is_the_constrained_optimum() -> None:
    """The arms stop where the static problem min Σ‖p_i − g‖² s.t. clearance ≥ d_s is solved."""
    from mpc._segment import closest_params
    from mpc._solvers import casadi, casadi_ops

    sc = thesis_scenario(same_goal=True, steps=80)
    tr = simulate(MPC(sc.config), sc)
    final = tr.states[-1, :, :3]
    goal = sc.goals(0)[:, :3]
    tro = np.asarray(sc.config.trocars)
    ca = casadi()
    p = ca.SX.sym("p", 3, 2)
    s, t = closest_params(ca.DM(tro[0]), p[:, 0], ca.DM(tro[1]), p[:, 1], casadi_ops())
    gap = ca.DM(tro[0]) + s * (p[:, 0] - tro[0]) - ca.DM(tro[1]) - t * (p[:, 1] - tro[1])
    r = 2 * sc.config.tool_radius + D_S
    nlp = {"x": ca.vec(p), "f": ca.sumsqr(p - ca.DM(goal.T)), "g": ca.sumsqr(gap) - r**2}
    solver = ca.nlpsol("static", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": False,
                                                 "ipopt.sb": "yes", "ipopt.tol": 1e-12})
    res = solver(x0=final.ravel(), lbg=0.0, ubg=np.inf)
    best = np.asarray(res["x"]).reshape(2, 3)
    assert np.max(np.abs(best - final)) < 1e-4
    cost = float(np.sum((final - goal) ** 2))
    assert cost <= float(res["f"]) * (1 + 1e-3) + 1e-12


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_moving_obstacles_never_violate_the_clearance(seed: int) -> None:
    """Two obstacle shafts at random poses near the paths, drifting at up to 2 mm/s."""
    rng = np.random.default_rng(seed)
    base = thesis_scenario()
    for _ in range(50):  # draw until the start is clear
        obs = []
        for _i in range(2):
            x, y = rng.uniform(-0.04, 0.04), rng.uniform(-0.02, 0.02)
            tip = (x, y, rng.uniform(-0.005, 0.008))
            far = (x + rng.uniform(-0.03, 0.03), y + rng.uniform(-0.03, 0.03), -0.08)
            obs.append(Obstacle(Capsule(far, tip, 0.004),
                                velocity_b=tuple(rng.uniform(-0.002, 0.002, 3))))
        sc = dataclasses.replace(base, obstacles=tuple(obs), steps=150)
        start = simulate(MPC(sc.config), dataclasses.replace(sc, steps=0))
        if start.clearance_sampled >= D_S + 1e-3:
            break
    tr = simulate(MPC(sc.config), sc)
    assert tr.clearance_sampled >= D_S - TOL
    assert tr.clearance_between >= D_S - TOL
    assert tr.speed_ratio <= 1.0 + TOL
