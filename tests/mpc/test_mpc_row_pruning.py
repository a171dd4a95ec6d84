"""Collision rows left out of the QP can never bind: the reachability bound is sound."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from mpc import MPC, MPCConfig
from mpc._segment import segment_closest
from mpc._types import FloatArray


def _first_rows(
    ctrl: MPC, tips: FloatArray, alpha: float, arrays: tuple[FloatArray, ...]
) -> tuple[FloatArray, FloatArray]:
    """The controller's bound from the current shafts (all in its scaled units)."""
    tro = np.asarray(ctrl.config.trocars) / (ctrl.config.u_max * ctrl.config.dt)
    now, _, _ = ctrl._shafts_closest(tro, tips[None], arrays[0][None], arrays[1][None])
    return ctrl._first_rows(now[0], alpha, arrays)


@pytest.mark.parametrize("seed", range(6))
def test_left_out_rows_stay_clear_for_every_plan_within_the_speed_limit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cfg = MPCConfig(trocars=((0.06, 0.0, 0.1), (-0.06, 0.0, 0.1)), horizon=20)
    ctrl = MPC(cfg)
    s = cfg.u_max * cfg.dt  # the controller's length unit
    checked = 0
    for _ in range(40):
        alpha = float(rng.uniform(0.1, 1.0))
        tips = rng.uniform(-0.06, 0.06, size=(2, 3)) * [1.0, 1.0, 0.3]
        nh = 3
        oa = rng.uniform(-0.08, 0.08, size=(nh, 3))
        ob = oa + rng.normal(scale=0.03, size=(nh, 3))
        va, vb = rng.normal(scale=0.003, size=(2, nh, 3))
        rad = rng.uniform(0.002, 0.006, size=nh)
        arrays = (oa / s, ob / s, va / s, vb / s, rad / s)
        obs_first, pair_first = _first_rows(ctrl, tips / s, alpha, arrays)
        # random plans at the speed limit; the swept motion of every interval, sub-sampled
        frac = np.linspace(0.0, 1.0, 5)
        k = np.arange(cfg.horizon)
        t = ((k[:, None] + frac[None]) * cfg.dt).ravel()  # (K·F,)
        interval = np.repeat(k, frac.size)
        tro = np.asarray(cfg.trocars)
        step = alpha * cfg.u_max * cfg.dt
        for target in range(nh + 2):
            # adversarial plans: both tips head at full speed for one obstacle's axis (or for
            # each other), re-aimed every interval; and one random plan
            path = [tips]
            for kk in range(cfg.horizon):
                now = path[-1]
                if target < nh:
                    _, _, goal = segment_closest(now, now, oa[target] + kk * cfg.dt * va[target],
                                                 ob[target] + kk * cfg.dt * vb[target])
                elif target == nh:
                    goal = now[::-1]
                else:
                    goal = now + rng.normal(size=(2, 3))
                move = goal - now
                move *= step / np.maximum(np.linalg.norm(move, axis=1, keepdims=True), 1e-12)
                path.append(now + move)
            path = np.stack(path)
            tip = ((1 - frac)[None, :, None, None] * path[:-1, None]
                   + frac[None, :, None, None] * path[1:, None]).reshape(-1, 2, 3)
            dist, _, _ = segment_closest(
                tro[None, :, None], tip[:, :, None], (oa + t[:, None, None] * va)[:, None],
                (ob + t[:, None, None] * vb)[:, None],
            )  # (K·F, arm, obstacle)
            left_out = interval[:, None, None] < obs_first[None]
            assert np.all(dist[left_out] >= (cfg.tool_radius + rad + cfg.d_s)[
                np.nonzero(left_out)[2]])
            checked += int(left_out.sum())
            pair, _, _ = segment_closest(tro[0], tip[:, 0], tro[1], tip[:, 1])
            left_out_pair = interval < pair_first[0]
            assert np.all(pair[left_out_pair] >= 2 * cfg.tool_radius + cfg.d_s)
            checked += int(left_out_pair.sum())
    assert checked > 1000  # rows were left out, and each was checked


def test_nothing_is_left_out_when_everything_is_close() -> None:
    cfg = MPCConfig(trocars=((0.01, 0.0, 0.1), (-0.01, 0.0, 0.1)))
    ctrl = MPC(cfg)
    s = cfg.u_max * cfg.dt
    tips = np.array([[0.005, 0.0, 0.0], [-0.005, 0.0, 0.0]])
    oa, ob = np.array([[0.0, 0.01, -0.05]]), np.array([[0.0, 0.01, 0.01]])
    zero = np.zeros((1, 3))
    obs_first, pair_first = _first_rows(
        ctrl, tips / s, 1.0, (oa / s, ob / s, zero, zero, np.array([0.004]) / s)
    )
    assert obs_first.tolist() == [[0], [0]] and pair_first.tolist() == [0]
