"""The look-ahead option: a predicted alpha per interval bounds the plan instead of a held
alpha; off by default (the same plan as before), the command applied now still obeys alpha."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("fcl")

from mpc import MPC, MPCInputError
from mpc._scenario import thesis_scenario


def _setup() -> tuple[MPC, np.ndarray, np.ndarray, list[object]]:
    sc = thesis_scenario(moving=False)
    return MPC(sc.config), sc.x0, sc.goals(0), list(sc.obstacles)


def test_held_alpha_given_explicitly_is_the_default_plan() -> None:
    ctrl, x, g, obs = _setup()
    a = ctrl.step(x, g, 0.6, obs)  # type: ignore[arg-type]
    ctrl2, _, _, _ = _setup()
    b = ctrl2.step(x, g, 0.6, obs, alpha_ahead=np.full(ctrl2.config.horizon, 0.6))  # type: ignore[arg-type]
    np.testing.assert_allclose(a.predicted, b.predicted, atol=1e-9)
    np.testing.assert_allclose(a.u, b.u, atol=1e-12)


def test_predicted_alpha_bounds_each_interval_of_the_plan() -> None:
    ctrl, x, g, obs = _setup()
    cfg = ctrl.config
    n = cfg.horizon
    ahead = np.linspace(0.8, 0.2, n)  # confidence predicted to fall
    res = ctrl.step(x, g, 0.8, obs, alpha_ahead=ahead)  # type: ignore[arg-type]
    assert res.status.ok
    d = 3
    moves = np.linalg.norm(np.diff(res.predicted[:, :, :d], axis=0), axis=2) / cfg.dt  # (N, arms)
    assert np.all(moves <= ahead[:, None] * cfg.u_max * (1 + 1e-6))
    held = MPC(cfg).step(x, g, 0.8, obs)  # type: ignore[arg-type]
    held_moves = np.linalg.norm(np.diff(held.predicted[:, :, :d], axis=0), axis=2) / cfg.dt
    assert held_moves[-1].max() > moves[-1].max() + 1e-4  # the held plan is faster at the end
    assert np.all(np.linalg.norm(res.u[:, :d], axis=1) <= 0.8 * cfg.u_max * (1 + 1e-9))
    assert res.min_clearance >= cfg.d_s - 1e-9


def test_bad_alpha_ahead_is_a_clear_error() -> None:
    ctrl, x, g, obs = _setup()
    n = ctrl.config.horizon
    for bad in (np.full(n - 1, 0.5), np.full(n, 1.5), np.full(n, np.nan), "high"):
        with pytest.raises(MPCInputError, match="alpha_ahead"):
            ctrl.step(x, g, 0.5, obs, alpha_ahead=bad)  # type: ignore[arg-type]
    ipopt = MPC(dataclasses.replace(ctrl.config, solver="ipopt"))
    with pytest.raises(MPCInputError, match="QP solver"):
        ipopt.step(x, g, 0.5, obs, alpha_ahead=np.full(n, 0.5))  # type: ignore[arg-type]
