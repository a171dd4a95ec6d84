"""Closed-loop scenarios of the thesis (§ 4.3.1, Fig. 4.7/4.8) for tests, benchmarks and demos.

Not part of the public API. :func:`thesis_scenario` builds the two-arm scene, :func:`simulate`
runs any controller with a ``step(x, goals, alpha, obstacles)`` method on it with a perfect
(kinematic) plant, and measures what the bars are about: clearance at and between samples,
speed against α·u_max, goals reached.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mpc._arrays import FloatArray
from mpc._segment import segment_closest
from mpc._types import Capsule, MPCConfig, MPCResult, Obstacle

__all__ = ["Scenario", "Trace", "simulate", "thesis_scenario"]


@dataclass(frozen=True, slots=True)
class Scenario:
    """A scene: config, start state, goal and alpha schedules, obstacles at t = 0."""

    config: MPCConfig
    x0: FloatArray
    goals: Callable[[int], FloatArray]
    alpha: Callable[[int], float]
    obstacles: tuple[Obstacle, ...]
    steps: int


@dataclass(frozen=True, slots=True)
class Trace:
    """Closed-loop record of :func:`simulate`."""

    states: FloatArray  # (steps + 1, n_arms, dim + 1)
    results: tuple[MPCResult, ...]
    clearance_sampled: float  # min over the samples
    clearance_between: float  # min over 20 sub-samples of every interval
    speed_ratio: float  # max over steps of ‖u_lin‖ / (α·u_max)
    goal_error: FloatArray  # final tip-to-goal distance per arm
    arm_obstacle: FloatArray  # (steps + 1, n_arms, n_obs) sampled clearances
    arm_arm: FloatArray  # (steps + 1,) clearance between arms 0 and 1 (inf for one arm)


def thesis_scenario(
    *, moving: bool = True, horizon: int = 20, steps: int = 160, same_goal: bool = False,
    solver: str = "piqp", swept: bool = True, dim: int = 3,
) -> Scenario:
    """The benchmark scene of issue 4 (after Fig. 4.7/4.8).

    Two arms (tool radius 2.5 mm) enter through trocars 10 cm above the workspace and must
    each cross a 4 mm obstacle capsule lying across its straight path; with ``moving`` the
    obstacles' tips drift at 2 mm/s toward the arms. Goals switch at step 70; alpha goes
    1.0 → 0.5 (step 40) → 0.8 (step 90). ``same_goal`` sends both arms to one point.
    ``dim=2`` is the planar version (the tool tips move in the plane of their trocars).
    """
    trocars: tuple[tuple[float, ...], ...]
    vel: tuple[float, ...]
    zero: tuple[float, ...]
    if dim == 3:
        trocars = ((0.06, 0.0, 0.10), (-0.06, 0.0, 0.10))
        x0 = np.array([[0.03, -0.03, 0.0, 0.0], [-0.03, -0.03, 0.0, 0.0]])
        goals_a = np.array([[0.03, 0.03, 0.0, 0.4], [-0.03, 0.03, 0.0, -0.4]])
        goals_b = np.array([[0.01, -0.02, 0.0, 0.0], [-0.02, -0.03, 0.005, 0.0]])
        same = np.array([[0.0, 0.03, 0.0, 0.0], [0.0, 0.03, 0.0, 0.0]])
        obs = [
            Capsule((0.03, 0.02, -0.08), (0.03, 0.0, 0.004), 0.004),
            Capsule((-0.03, 0.03, -0.08), (-0.03, 0.005, 0.002), 0.004),
        ]
        vel = (0.0, -0.002, 0.0) if moving else (0.0, 0.0, 0.0)
        zero = (0.0, 0.0, 0.0)
    else:
        trocars = ((0.05, 0.10), (-0.05, 0.10))
        x0 = np.array([[0.04, 0.0, 0.0], [-0.04, 0.0, 0.0]])
        goals_a = np.array([[0.006, 0.0, 0.4], [-0.006, 0.005, -0.4]])
        goals_b = np.array([[0.035, 0.02, 0.0], [-0.03, 0.025, 0.0]])
        same = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        obs = [
            Capsule((0.02, -0.10), (0.02, 0.01), 0.004),
            Capsule((-0.02, -0.10), (-0.02, 0.005), 0.004),
        ]
        vel = (0.002, 0.0) if moving else (0.0, 0.0)
        zero = (0.0, 0.0)
    obstacles = (
        Obstacle(obs[0], velocity_a=zero, velocity_b=vel),
        Obstacle(obs[1], velocity_a=zero, velocity_b=vel if dim == 3 else (-vel[0], vel[1])),
    )
    cfg = MPCConfig(
        trocars=trocars, dt=0.1, horizon=horizon, u_max=0.03, w_max=0.5, d_s=0.003,
        tool_radius=0.0025, solver=solver,  # type: ignore[arg-type]
        swept=swept,
    )

    def goals(k: int) -> FloatArray:
        if same_goal:
            return same
        return goals_a if k < 70 else goals_b

    def alpha(k: int) -> float:
        return 1.0 if k < 40 else (0.5 if k < 90 else 0.8)

    return Scenario(cfg, x0, goals, alpha, obstacles, steps)


def _obstacles_at(obstacles: tuple[Obstacle, ...], t: float) -> tuple[Obstacle, ...]:
    return tuple(Obstacle(o.at(t), o.velocity_a, o.velocity_b) for o in obstacles)


def _clearances(
    cfg: MPCConfig, tips: FloatArray, obstacles: tuple[Obstacle, ...], t: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Clearances for tips (S, na, d) at times t (S,): (S, na, nh) and arm–arm (S,)."""
    tro = np.broadcast_to(np.asarray(cfg.trocars)[None], tips.shape)
    na = tips.shape[1]
    if obstacles:
        oa = np.array([o.capsule.a for o in obstacles])[None] + t[:, None, None] * np.array(
            [o.velocity_a for o in obstacles])[None]
        ob = np.array([o.capsule.b for o in obstacles])[None] + t[:, None, None] * np.array(
            [o.velocity_b for o in obstacles])[None]
        r = np.array([o.capsule.radius for o in obstacles])
        dist, _, _ = segment_closest(tro[:, :, None], tips[:, :, None], oa[:, None], ob[:, None])
        ao = dist - r[None, None] - cfg.tool_radius
    else:
        ao = np.full((tips.shape[0], na, 0), math.inf)
    if na >= 2:
        dist, _, _ = segment_closest(tro[:, 0], tips[:, 0], tro[:, 1], tips[:, 1])
        aa = dist - 2.0 * cfg.tool_radius
    else:
        aa = np.full(tips.shape[0], math.inf)
    return ao, aa


def simulate(controller: object, scenario: Scenario) -> Trace:
    """Run ``controller`` in closed loop on ``scenario`` with an exact kinematic plant."""
    cfg = scenario.config
    d = cfg.dim
    step = controller.step  # type: ignore[attr-defined]
    x = scenario.x0.copy()
    states = [x.copy()]
    results: list[MPCResult] = []
    between = math.inf
    ratio = 0.0
    sub = np.linspace(0.0, 1.0, 21)
    for k in range(scenario.steps):
        t = k * cfg.dt
        obs_now = _obstacles_at(scenario.obstacles, t)
        alpha = scenario.alpha(k)
        res: MPCResult = step(x, scenario.goals(k), alpha, obs_now)
        results.append(res)
        speed = float(np.max(np.linalg.norm(res.u[:, :d], axis=1)))
        if alpha > 0:
            ratio = max(ratio, speed / (alpha * cfg.u_max))
        x_next = x + cfg.dt * res.u
        tips = (1 - sub)[:, None, None] * x[None, :, :d] + sub[:, None, None] * x_next[None, :, :d]
        ao, aa = _clearances(cfg, tips, obs_now, sub * cfg.dt)
        between = min(between, float(np.min(ao)) if ao.size else math.inf, float(np.min(aa)))
        x = x_next
        states.append(x.copy())
    st = np.asarray(states)
    times = np.arange(st.shape[0], dtype=np.float64) * cfg.dt
    ao, aa = _clearances(cfg, st[:, :, :d], scenario.obstacles, times)
    sampled = min(float(np.min(ao)) if ao.size else math.inf, float(np.min(aa)))
    goal = scenario.goals(scenario.steps - 1)
    return Trace(
        states=st,
        results=tuple(results),
        clearance_sampled=sampled,
        clearance_between=min(between, sampled),
        speed_ratio=ratio,
        goal_error=np.linalg.norm(st[-1, :, :d] - goal[:, :d], axis=1),
        arm_obstacle=ao,
        arm_arm=aa,
    )
