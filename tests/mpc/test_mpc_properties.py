"""Property test: on random valid scenes ``step`` never raises and never commands an unsafe move."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("casadi")
pytest.importorskip("fcl")

from mpc import MPC, Capsule, MPCConfig, Obstacle
from mpc._scenario import _clearances

CFG = MPCConfig(trocars=((0.04, 0.1), (-0.04, 0.1)), horizon=8)
CTRL = MPC(CFG)
coord = st.floats(-0.05, 0.05, allow_nan=False)
speed = st.floats(-0.01, 0.01, allow_nan=False)


@settings(max_examples=80, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(
    tips=st.lists(coord, min_size=4, max_size=4),
    goals=st.lists(coord, min_size=4, max_size=4),
    alpha=st.floats(0.0, 1.0),
    obstacles=st.lists(
        st.tuples(coord, coord, coord, coord, st.floats(0.0, 0.006), speed, speed),
        max_size=3,
    ),
)
def test_step_is_total_and_safe(
    tips: list[float], goals: list[float], alpha: float,
    obstacles: list[tuple[float, ...]],
) -> None:
    x = np.array([[tips[0], tips[1], 0.0], [tips[2], tips[3], 0.0]])
    g = np.array([[goals[0], goals[1], 0.0], [goals[2], goals[3], 0.0]])
    obs = [
        Obstacle(Capsule((ax, ay - 0.1), (bx, by), r), velocity_b=(vx, vy))
        for ax, ay, bx, by, r, vx, vy in obstacles
    ]
    CTRL.reset()
    res = CTRL.step(x, g, alpha, obs)  # must not raise, whatever the scene
    speeds = np.linalg.norm(res.u[:, :2], axis=1)
    assert np.all(speeds <= alpha * CFG.u_max + 1e-12)
    assert np.all(np.abs(res.u[:, 2]) <= alpha * CFG.w_max + 1e-12)
    sub = np.linspace(0.0, 1.0, 11)
    path = (1 - sub)[:, None, None] * x[None, :, :2] + sub[:, None, None] * (
        x[None, :, :2] + CFG.dt * res.u[None, :, :2]
    )
    ao, aa = _clearances(CFG, path, tuple(obs), sub * CFG.dt)
    worst = np.minimum(ao.min(axis=(1, 2)) if ao.size else np.inf, aa)
    if res.status.ok:  # a solved move keeps d_s, or at least does not get closer
        assert worst[1:].min() >= min(CFG.d_s, worst[0]) - 1e-6
