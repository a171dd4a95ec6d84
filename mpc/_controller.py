"""The MPC of eq. 4.10: a linearised sparse QP (PIQP) or the exact NLP (IPOPT)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from mpc._segment import segment_closest
from mpc._speed import speed_polytope
from mpc._types import (
    Capsule,
    FloatArray,
    MPCConfig,
    MPCInputError,
    MPCResult,
    MPCStatus,
    Obstacle,
)
from mpc._waypoints import plan_waypoint

__all__ = ["MPC"]

_CHECK_TOL = 1e-7  # metres: accepted solver round-off on the safety check of the first move
_SUBSAMPLES = np.linspace(0.0, 1.0, 9)


def _rotations(vertex: FloatArray, dirs: FloatArray) -> FloatArray:
    """Rotation matrices (..., d, d) taking the unit ``vertex`` to the directions ``dirs``."""
    d = vertex.shape[0]
    norm = np.linalg.norm(dirs, axis=-1)
    out = np.broadcast_to(np.eye(d), (*dirs.shape[:-1], d, d)).copy()
    ok = norm > 1e-6
    if not np.any(ok):
        return out
    u = dirs[ok] / norm[ok][:, None]
    if d == 2:
        ang = np.arctan2(u[:, 1], u[:, 0]) - math.atan2(vertex[1], vertex[0])
        c, s = np.cos(ang), np.sin(ang)
        out[ok] = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
        return out
    w = np.cross(vertex[None, :], u)
    c = u @ vertex
    s2 = np.sum(w * w, axis=-1)
    wx = np.zeros((u.shape[0], 3, 3))
    wx[:, 0, 1], wx[:, 0, 2], wx[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    wx[:, 1, 0], wx[:, 2, 0], wx[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    fac = np.where(s2 > 1e-12, (1.0 - c) / np.maximum(s2, 1e-12), 0.0)
    rot = np.eye(3)[None] + wx + (wx @ wx) * fac[:, None, None]
    opposite = (s2 <= 1e-12) & (c < 0)
    if np.any(opposite):  # half turn about an axis perpendicular to the vertex
        perp = np.cross(vertex, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(vertex, [0.0, 1.0, 0.0])
        perp /= np.linalg.norm(perp)
        rot[opposite] = 2.0 * np.outer(perp, perp) - np.eye(3)
    out[ok] = rot
    return out


def _unit_normals(x1: FloatArray, x2: FloatArray, dist: FloatArray, alt: FloatArray) -> FloatArray:
    """Unit vectors x2→x1, or ``alt`` (normalised) where the points coincide."""
    n = x1 - x2
    bad = dist < 1e-9
    if np.any(bad):
        n = np.where(bad[..., None], alt, n)
        dist = np.linalg.norm(n, axis=-1)
        n = np.where((dist < 1e-12)[..., None], np.eye(n.shape[-1])[0], n)
        dist = np.linalg.norm(n, axis=-1)
    return np.asarray(n / dist[..., None], dtype=np.float64)


class _QPPattern:
    """Fixed sparsity of the linearised QP for one obstacle count (built once, cached).

    Stage-wise (OCP) layout, as HPIPM wants it: variables ``[x0 u0 x1 u1 … x_N]`` with
    ``x_k`` the tip positions of all arms and ``u_k = [Δp_k, s_k]`` (the move over interval k
    and its collision slack); rows ``[gap0 con0 gap1 con1 …]`` with the gaps
    ``x_k + Δp_k − x_{k+1} = 0``. Interval k's collision rows bind ``x_k + Δp_k`` (its end) and,
    from k = 1 on, ``x_k`` (its start); its speed rows bind ``Δp_k``.
    """

    def __init__(self, cfg: MPCConfig, n_obs: int, backend: str) -> None:
        from mpc._solvers import SparseQP

        na, d, big_n = cfg.n_arms, cfg.dim, cfg.horizon
        normals, _, _ = speed_polytope(d, cfg.speed_facets)
        nf = normals.shape[0]
        nx = na * d
        self.pairs = [(a, b) for a in range(na) for b in range(a + 1, na)]
        npair = len(self.pairs)
        nu = nx + 1 + npair  # [Δp, slack, one plane offset per arm pair]
        self.nx, self.nu = nx, nu
        n_rows_b = na * n_obs + 2 * npair
        n_rows_a = na * n_obs + 2 * npair if cfg.swept else 0
        self.n_rows_a0 = 2 * npair if cfg.swept else 0  # stage 0 has the pair rows only

        def xs(k: int, a: int) -> list[int]:
            return [k * (nx + nu) + a * d + j for j in range(d)]

        def us(k: int, a: int) -> list[int]:
            return [k * (nx + nu) + nx + a * d + j for j in range(d)]

        def sl(k: int) -> int:
            return k * (nx + nu) + nx + nx

        def cc(k: int, j: int) -> int:
            return sl(k) + 1 + j

        rows: list[int] = []
        cols: list[int] = []
        row = 0
        ng: list[int] = []

        def put(columns: list[int]) -> None:
            nonlocal row
            rows.extend([row] * len(columns))
            cols.extend(columns)
            row += 1

        for k in range(big_n):
            for i in range(nx):  # gap rows
                put([k * (nx + nu) + i, k * (nx + nu) + nx + i, (k + 1) * (nx + nu) + i])
            first = row
            for a in range(na):
                for _f in range(nf):
                    put(us(k, a))
            for a in range(na):
                for _h in range(n_obs):
                    put([*xs(k, a), *us(k, a), sl(k)])
            for j, (a, b) in enumerate(self.pairs):
                put([*xs(k, a), *us(k, a), sl(k), cc(k, j)])
                put([*xs(k, b), *us(k, b), sl(k), cc(k, j)])
            if cfg.swept:
                if k >= 1:
                    for a in range(na):
                        for _h in range(n_obs):
                            put([*xs(k, a), sl(k)])
                for j, (a, b) in enumerate(self.pairs):  # stage 0 too: x_0 is fixed by bounds
                    put([*xs(k, a), sl(k), cc(k, j)])
                    put([*xs(k, b), sl(k), cc(k, j)])
            ng.append(row - first)
        ng.append(0)
        self.m = row
        self.n = big_n * (nx + nu) + nx
        self.nf = nf
        self.n_rows_b, self.n_rows_a = n_rows_b, n_rows_a
        structure = {"N": big_n, "nx": [nx] * (big_n + 1), "nu": [nu] * big_n + [0], "ng": ng}
        self.qp = SparseQP(self.n, self.m, np.asarray(rows), np.asarray(cols), backend, structure)


class MPC:
    """Model-predictive controller of one or more laparoscopic tools (thesis eq. 4.10).

    Parameters
    ----------
    config
        The validated settings; the number of arms and the dimension come from its trocars.

    Notes
    -----
    Each arm's state is its tip position (2 or 3 coordinates) followed by θ, the roll about the
    shaft. The capsule of an arm is the segment from its trocar to its tip. θ enters neither the
    geometry nor the linear speed limit, so its part of eq. 4.10 is separable and solved in
    closed form (move toward the goal angle at α·w_max, which minimises every term at once);
    the positions go to the optimiser.

    The ``piqp`` solver linearises each collision constraint at the previous plan: for every
    interval [k, k+1] and pair it takes the closest points of the shafts (batched closed form,
    tested equal to python-fcl), puts a separating plane through the obstacle's support over
    the whole interval (obstacles move linearly) and requires the arm's tip at both k and k+1
    on the far side: the shaft sweeps the triangle trocar–tip(k)–tip(k+1), so the motion
    between the samples stays clear too. Between two arms the plane's offset is a decision
    variable, so the arms share the clearance where their costs balance. The speed ball is
    replaced by an inscribed polytope, rotated so that a vertex points along the previous
    plan's motion. Collision rows after the first move carry a heavily weighted L1 slack (the
    plan may be relaxed in the future, status ``RELAXED``); the first move's rows are hard and
    the first move is checked once more on sub-samples with the exact distance. A jump of the
    goal, of alpha or of the waypoint re-linearises and solves a second QP.
    """

    def __init__(self, config: MPCConfig) -> None:
        if not isinstance(config, MPCConfig):
            raise MPCInputError(f"MPC needs an MPCConfig, got {config!r}")
        from mpc._solvers import casadi

        casadi()  # fail early, with the install hint, when the extra is missing
        self.config = config
        self._scale = config.u_max * config.dt  # internal length unit: one full-speed step
        self._trocars = np.asarray(config.trocars, dtype=np.float64)
        self._normals, self._eff, self._vertex = speed_polytope(config.dim, config.speed_facets)
        self._patterns: dict[int, _QPPattern] = {}
        self._backend = "piqp"
        pairs = [(a, b) for a in range(config.n_arms) for b in range(a + 1, config.n_arms)]
        self._pair_index = ([a for a, _ in pairs], [b for _, b in pairs])
        self._references: dict[int, Any] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan, waypoint latches and solver state."""
        self._prev: FloatArray | None = None  # scaled positions (N+1, n_arms, dim)
        self._prev_goal: FloatArray | None = None
        self._prev_alpha = -1.0
        self._prev_raw_goal: FloatArray | None = None
        self._goal_jumped = True
        self._latched = [False] * self.config.n_arms
        self._latch_goal: list[FloatArray | None] = [None] * self.config.n_arms

    # ------------------------------------------------------------------ inputs
    def _state(self, value: npt.ArrayLike, what: str) -> FloatArray:
        cfg = self.config
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise MPCInputError(f"{what} must be numbers, got {value!r}") from exc
        if arr.ndim == 1 and cfg.n_arms == 1:
            arr = arr[None, :]
        if arr.shape != (cfg.n_arms, cfg.dim + 1):
            raise MPCInputError(
                f"{what} must have shape ({cfg.n_arms}, {cfg.dim + 1}) — per arm the tip "
                f"position then θ — got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise MPCInputError(f"{what} must be finite, got {arr.tolist()!r}")
        return arr

    def _obstacles(self, obstacles: Sequence[Obstacle]) -> list[Obstacle]:
        out = list(obstacles)
        for i, o in enumerate(out):
            if not isinstance(o, Obstacle):
                raise MPCInputError(f"obstacles[{i}] must be an Obstacle, got {o!r}")
            if o.capsule.dim != self.config.dim:
                raise MPCInputError(
                    f"obstacles[{i}] has {o.capsule.dim} coordinates, the controller "
                    f"{self.config.dim}"
                )
        return out

    # ------------------------------------------------------------------ step
    def step(
        self,
        x: npt.ArrayLike,
        goals: npt.ArrayLike,
        alpha: float,
        obstacles: Sequence[Obstacle] = (),
    ) -> MPCResult:
        """One control step: the command to apply now, and the plan behind it.

        Parameters
        ----------
        x
            Current state, shape ``(n_arms, dim + 1)`` (tip position, then θ); a flat
            ``(dim + 1,)`` is accepted for one arm.
        goals
            Goal states, same shape.
        alpha
            Confidence in [0, 1]; scales both speed limits.
        obstacles
            Obstacle capsules with their constant velocities over the horizon.

        Returns
        -------
        MPCResult
            Never raised for a hard situation: a failed or unsafe solve gives a fallback status
            and a safe command, and the next call starts from a fresh solver state.

        Raises
        ------
        MPCInputError
            NaN/inf or wrongly shaped states, alpha outside [0, 1], bad obstacles.
        """
        t0 = time.perf_counter()
        cfg = self.config
        xs = self._state(x, "x")
        gs = self._state(goals, "goals")
        if isinstance(alpha, bool) or not isinstance(alpha, int | float | np.floating):
            raise MPCInputError(f"alpha must be a number in [0, 1], got {alpha!r}")
        alpha = float(alpha)
        if not 0.0 <= alpha <= 1.0:
            raise MPCInputError(
                f"alpha must be in [0, 1] (the action-recognition confidence), got {alpha!r}"
            )
        obs = self._obstacles(obstacles)
        d = cfg.dim
        tips, goal_pos = xs[:, :d], gs[:, :d]
        self._goal_jumped = self._prev_raw_goal is None or bool(
            np.max(np.linalg.norm(goal_pos - self._prev_raw_goal, axis=1)) > cfg.jump_tolerance
        )
        self._prev_raw_goal = goal_pos.copy()
        waypoints = self._waypoints(tips, goal_pos, obs) if cfg.use_waypoints else goal_pos.copy()
        omega, theta_path = self._theta(xs[:, d], gs[:, d], alpha)
        try:
            plan, iters, slack, msg = self._solve_positions(tips, waypoints, alpha, obs)
            status = MPCStatus.RELAXED if slack > 1e-6 else MPCStatus.SOLVED
            u_lin = (plan[1] - plan[0]) / cfg.dt
            u_lin = self._clip_speed(u_lin, alpha)
            plan[1] = plan[0] + cfg.dt * u_lin
            unsafe, min_clearance = self._check(plan, obs)
            if unsafe:
                raise _Unsafe(unsafe)
        except Exception as exc:  # never raise for a hard situation; fall back
            self._prev = None
            self._patterns.clear()
            self._references.clear()
            u_lin, status = self._fallback(tips, alpha, obs)
            plan = np.repeat((tips + cfg.dt * u_lin)[None], cfg.horizon + 1, axis=0)
            plan[0] = tips
            iters, msg = 0, f"fallback after: {exc}"
            _, min_clearance = self._check(plan, obs)
        predicted = np.concatenate([plan, theta_path[:, :, None]], axis=2)
        if not status.ok:
            predicted[1:, :, d] = predicted[1, :, d]
        u = np.concatenate([u_lin, omega[:, None]], axis=1)
        for arr in (u, predicted, waypoints):
            arr.setflags(write=False)  # the result is a frozen value
        return MPCResult(
            u=u,
            predicted=predicted,
            waypoints=waypoints,
            status=status,
            min_clearance=min_clearance,
            solve_time=time.perf_counter() - t0,
            iterations=iters,
            message=msg,
        )

    # ------------------------------------------------------------------ parts
    def _waypoints(self, tips: FloatArray, goals: FloatArray, obs: list[Obstacle]) -> FloatArray:
        cfg = self.config
        out = goals.copy()
        placed: list[Capsule] = [o.capsule for o in obs]
        for i in range(cfg.n_arms):
            prev_goal = self._latch_goal[i]
            if prev_goal is None or np.linalg.norm(goals[i] - prev_goal) > cfg.jump_tolerance:
                self._latched[i] = False
                self._latch_goal[i] = goals[i].copy()
            tool = Capsule(tuple(self._trocars[i]), tuple(tips[i]), cfg.tool_radius)
            if np.linalg.norm(goals[i] - tips[i]) <= cfg.waypoint_tolerance:
                self._latched[i] = True  # at the goal already: nothing to plan around
            if not self._latched[i]:
                w = plan_waypoint(
                    tool, goals[i], placed, d_s=cfg.d_s, margin=cfg.waypoint_margin,
                    samples=cfg.escape_samples,
                )
                if np.linalg.norm(w - goals[i]) > 1e-12 and (
                    np.linalg.norm(w - tips[i]) <= cfg.waypoint_tolerance
                ):
                    self._latched[i] = True  # waypoint reached: head for the goal
                else:
                    out[i] = w
            placed.append(tool)  # first come, first served
        return out

    def _theta(
        self, theta: FloatArray, goal: FloatArray, alpha: float
    ) -> tuple[FloatArray, FloatArray]:
        cfg = self.config
        step = alpha * cfg.w_max * cfg.dt
        k = np.arange(cfg.horizon + 1)[:, None]
        path = theta[None, :] + np.clip(goal - theta, -k * step, k * step)
        return (path[1] - path[0]) / cfg.dt, path

    def _clip_speed(self, u: FloatArray, alpha: float) -> FloatArray:
        limit = alpha * self.config.u_max
        speed = np.linalg.norm(u, axis=1)
        factor = np.where(speed > limit, limit / np.maximum(speed, 1e-300), 1.0)
        return np.asarray(u * factor[:, None], dtype=np.float64)

    def _obstacle_arrays(self, obs: list[Obstacle]) -> tuple[FloatArray, ...]:
        s = self._scale
        d = self.config.dim
        if not obs:
            z = np.zeros((0, d))
            return z, z, z, z, np.zeros(0)
        oa = np.array([o.capsule.a for o in obs]) / s
        ob = np.array([o.capsule.b for o in obs]) / s
        va = np.array([o.velocity_a for o in obs]) / s
        vb = np.array([o.velocity_b for o in obs]) / s
        r = np.array([o.capsule.radius for o in obs]) / s
        return oa, ob, va, vb, r

    def _solve_positions(
        self, tips: FloatArray, goals: FloatArray, alpha: float, obs: list[Obstacle]
    ) -> tuple[FloatArray, int, float, str]:
        cfg = self.config
        s = self._scale
        p0 = tips / s
        g = goals / s
        if self._prev is None:
            guess = np.repeat(p0[None], cfg.horizon + 1, axis=0)
            jump = True
        else:
            guess = np.concatenate([self._prev[1:], self._prev[-1:]], axis=0)
            guess[0] = p0
            # a jump: the supervisor's goal moved, alpha changed, or the tracked waypoint
            # switched (moved by more than one full-speed step; Algorithm 1's waypoint also
            # slides a little every step as the motion plane turns, which is no jump)
            jump = (
                self._prev_goal is None
                or self._goal_jumped
                or float(np.max(np.linalg.norm(g - self._prev_goal, axis=1))) > 1.0
                or abs(alpha - self._prev_alpha) > 1e-9
            )
        arrays = self._obstacle_arrays(obs)
        if cfg.solver == "ipopt":
            plan, iters, ok, msg = self._solve_ipopt(p0, g, alpha, arrays, guess)
            slack = 0.0
        else:
            iters = 0
            plan, slack, ok, msg = guess, 0.0, True, ""
            for _ in range(2 if jump else 1):
                plan, slack, ok, msg = self._solve_qp(p0, g, alpha, arrays, plan)
                iters += 1
                if not ok:
                    break
        if not ok:
            raise RuntimeError(f"solver failed: {msg}")
        self._prev = plan
        self._prev_goal = g
        self._prev_alpha = alpha
        return plan * s, iters, slack * s, msg

    def _solve_qp(
        self, p0: FloatArray, g: FloatArray, alpha: float, arrays: tuple[FloatArray, ...],
        lin: FloatArray,
    ) -> tuple[FloatArray, float, bool, str]:
        cfg = self.config
        oa, ob, va, vb, rad = arrays
        nh = oa.shape[0]
        pat = self._patterns.get(nh)
        if pat is None:
            pat = self._patterns[nh] = _QPPattern(cfg, nh, self._backend)
        na, d, big_n, nx, nu = cfg.n_arms, cfg.dim, cfg.horizon, pat.nx, pat.nu
        s = self._scale
        tro = self._trocars / s
        stride = nx + nu
        # cost: sum_{k>=1} |x_k - g|^2 + rho * s_k (+ tiny regularisation of the moves)
        h = np.full((big_n + 1, stride), 1e-6)
        q = np.zeros((big_n + 1, stride))
        h[1:, :nx] = 2.0
        q[1:, :nx] = -2.0 * g.ravel()
        q[:, 2 * nx] = cfg.slack_weight
        h, q = h.ravel()[: pat.n], q.ravel()[: pat.n]
        # speed polytope, rotated toward the previous motion: (N, na, F, d)
        rot = _rotations(self._vertex, lin[1:] - lin[:-1])
        nrm = np.einsum("kaij,fj->kafi", rot, self._normals)
        blocks: list[FloatArray] = [
            np.broadcast_to([1.0, 1.0, -1.0], (big_n, nx, 3)).reshape(big_n, -1),
            nrm.reshape(big_n, -1),
        ]
        lo: list[FloatArray] = [np.zeros((big_n, nx)), np.full((big_n, na * pat.nf), -np.inf)]
        hi: list[FloatArray] = [
            np.zeros((big_n, nx)), np.full((big_n, na * pat.nf), self._eff * alpha)
        ]
        a_blocks: list[FloatArray] = []
        a_lo: list[FloatArray] = []
        if cfg.swept:
            tips_lin = 0.5 * (lin[:-1] + lin[1:])
            t_lin = (np.arange(big_n) + 0.5) * cfg.dt
        else:
            tips_lin = lin[1:]
            t_lin = (np.arange(big_n) + 1.0) * cfg.dt
        r_tool = cfg.tool_radius / s
        d_s = cfg.d_s / s
        if nh:
            oa_t = oa[None] + t_lin[:, None, None] * va[None]
            ob_t = ob[None] + t_lin[:, None, None] * vb[None]
            dist, x1, x2 = segment_closest(
                tro[None, :, None], tips_lin[:, :, None], oa_t[:, None], ob_t[:, None]
            )
            alt = tips_lin[:, :, None] - 0.5 * (oa_t + ob_t)[:, None]
            n = _unit_normals(x1, x2, dist, alt)  # (N, na, nh, d)
            ends = [(np.arange(big_n) + 1.0) * cfg.dt]
            if cfg.swept:
                ends.append(np.arange(big_n) * cfg.dt)
            pts = np.concatenate(
                [
                    np.stack([oa[None] + t[:, None, None] * va[None],
                              ob[None] + t[:, None, None] * vb[None]], axis=2)
                    for t in ends
                ],
                axis=2,
            )  # (N, nh, P, d)
            c = np.max(np.einsum("kahd,khpd->kahp", n, pts), axis=3)
            bound = (c + (r_tool + rad + d_s)[None, None, :]).reshape(big_n, -1)
            ones = np.ones((*n.shape[:3], 1))
            blocks.append(np.concatenate([n, n, ones], axis=3).reshape(big_n, -1))
            lo.append(bound)
            a_blocks.append(np.concatenate([n, ones], axis=3).reshape(big_n, -1))
            a_lo.append(bound)
        if pat.pairs:
            ia = [a for a, _ in pat.pairs]
            ib = [b for _, b in pat.pairs]
            pair_lin = tips_lin.copy()
            if cfg.swept:
                pair_lin[0] = lin[0]  # interval 0 at the actual shafts: x_0 is certified too
            dist, x1, x2 = segment_closest(
                tro[ia][None], pair_lin[:, ia], tro[ib][None], pair_lin[:, ib]
            )
            n = _unit_normals(x1, x2, dist, pair_lin[:, ia] - pair_lin[:, ib])  # (N, P, d)
            # separating plane n·y = c with a free offset c per interval and pair: tip a on
            # n·y ≥ c + R/2, tip b on n·y ≤ c − R/2 (the offset settles where the two arms'
            # costs balance; the trocar ends are left to the exact check of the first move,
            # a fixed trocar on the plane would freeze the shaft's rotation about it)
            half = 0.5 * (2.0 * r_tool + d_s)
            one = np.ones((*n.shape[:2], 1))
            blocks.append(np.concatenate(
                [n, n, one, -one, -n, -n, one, one], axis=-1
            ).reshape(big_n, -1))
            hh = np.full(n.shape[:2], half)
            lo.append(np.stack([hh, hh], axis=2).reshape(big_n, -1))
            a_blocks.append(
                np.concatenate([n, one, -one, -n, one, one], axis=-1).reshape(big_n, -1)
            )
            lo_a = np.stack([hh, hh], axis=2)
            if cfg.swept:  # stage 0: never ask for more than the current shafts already have
                gap0 = 0.5 * (np.einsum("pd,pd->p", n[0], p0[ia] - p0[ib]))
                lo_a[0] = np.minimum(hh[0], gap0)[:, None]
            a_lo.append(lo_a.reshape(big_n, -1))
        n_b = pat.n_rows_b
        hi.append(np.full((big_n, n_b), np.inf))
        stage_vals = np.concatenate(blocks, axis=1)
        stage_lo = np.concatenate(lo, axis=1)
        stage_hi = np.concatenate(hi, axis=1)
        if pat.n_rows_a:
            av = np.concatenate(a_blocks, axis=1)
            alo = np.concatenate(a_lo, axis=1)
            n0 = pat.n_rows_a0  # stage 0 keeps only the trailing pair rows
            v0 = av[0, av.shape[1] - n0 * (d + 2):] if n0 else av[0, :0]
            l0 = alo[0, alo.shape[1] - n0:] if n0 else alo[0, :0]
            vals = np.concatenate(
                [stage_vals[0], v0, np.concatenate([stage_vals[1:], av[1:]], 1).ravel()]
            )
            lba = np.concatenate(
                [stage_lo[0], l0, np.concatenate([stage_lo[1:], alo[1:]], 1).ravel()]
            )
            uba = np.concatenate([
                stage_hi[0], np.full(l0.shape, np.inf),
                np.concatenate([stage_hi[1:], np.full(alo[1:].shape, np.inf)], 1).ravel(),
            ])
        else:
            vals, lba, uba = stage_vals.ravel(), stage_lo.ravel(), stage_hi.ravel()
        lbx = np.full((big_n + 1, stride), -np.inf)
        ubx = np.full((big_n + 1, stride), np.inf)
        lbx[0, :nx] = ubx[0, :nx] = p0.ravel()
        lbx[:, 2 * nx] = 0.0
        ubx[0, 2 * nx] = 0.0  # the first move is hard
        z, ok, msg = pat.qp.solve(h, q, vals, lba, uba, lbx.ravel()[: pat.n], ubx.ravel()[: pat.n])
        if not ok or not np.all(np.isfinite(z)):
            return lin, 0.0, False, msg
        zz = np.concatenate([z, np.zeros(nu)]).reshape(big_n + 1, stride)
        plan = zz[:, :nx].reshape(big_n + 1, na, d).copy()
        plan[0] = p0
        return plan, float(np.max(zz[:big_n, 2 * nx])), True, msg

    def _solve_ipopt(
        self, p0: FloatArray, g: FloatArray, alpha: float, arrays: tuple[FloatArray, ...],
        guess: FloatArray,
    ) -> tuple[FloatArray, int, bool, str]:
        from mpc._solvers import IpoptReference

        cfg = self.config
        oa, ob, va, vb, rad = arrays
        nh = oa.shape[0]
        ref = self._references.get(nh)
        if ref is None:
            ref = self._references[nh] = IpoptReference(
                self._trocars / self._scale, cfg.horizon, nh, cfg.tool_radius / self._scale,
                cfg.d_s / self._scale, cfg.dt,
            )
        packed = np.concatenate([oa, ob, va, vb, rad[:, None]], axis=1)
        z, ok, msg, iters = ref.solve(guess[1:].ravel(), p0, g, alpha, packed)
        plan = np.concatenate([p0[None], z.reshape(cfg.horizon, cfg.n_arms, cfg.dim)], axis=0)
        return plan, iters, ok and bool(np.all(np.isfinite(z))), msg

    def _profile(self, tips: FloatArray, times: FloatArray, obs: list[Obstacle]) -> FloatArray:
        """Smallest clearance (arm–obstacle and arm–arm) for tips (S, n_arms, dim) at times (S,)."""
        cfg = self.config
        tro = self._trocars
        out = np.full(tips.shape[0], math.inf)
        if obs:
            oa = np.array([o.capsule.a for o in obs])
            ob = np.array([o.capsule.b for o in obs])
            va = np.array([o.velocity_a for o in obs])
            vb = np.array([o.velocity_b for o in obs])
            r = np.array([o.capsule.radius for o in obs])
            tt = times[:, None, None]
            dist, _, _ = segment_closest(
                tro[None, :, None], tips[:, :, None], (oa[None] + tt * va[None])[:, None],
                (ob[None] + tt * vb[None])[:, None],
            )
            out = np.minimum(out, np.min(dist - r - cfg.tool_radius, axis=(1, 2)))
        if cfg.n_arms > 1:
            ia, ib = self._pair_index
            dist, _, _ = segment_closest(tro[ia][None], tips[:, ia], tro[ib][None], tips[:, ib])
            out = np.minimum(out, np.min(dist, axis=1) - 2.0 * cfg.tool_radius)
        return out

    def _check(
        self, plan: FloatArray, obs: list[Obstacle]
    ) -> tuple[str, float]:
        """Safety check of the first move (sub-sampled) and the plan's smallest clearance."""
        cfg = self.config
        fr = _SUBSAMPLES if cfg.swept else np.array([0.0, 1.0])
        sub = (1.0 - fr)[:, None, None] * plan[0][None] + fr[:, None, None] * plan[1][None]
        horizon = np.arange(1, plan.shape[0], dtype=np.float64) * cfg.dt
        prof = self._profile(
            np.concatenate([sub, plan[1:]]), np.concatenate([fr * cfg.dt, horizon]), obs
        )
        before, first = float(prof[0]), float(np.min(prof[1:fr.size]))
        min_clearance = float(np.min(prof[fr.size:]))
        if first < cfg.d_s - _CHECK_TOL and not (
            before < cfg.d_s - _CHECK_TOL and first >= before - _CHECK_TOL
        ):  # (already too close is accepted when the move does not make it worse)
            return f"first move would leave {first:.6g} m clearance < d_s", min_clearance
        return "", min_clearance

    def _fallback(
        self, tips: FloatArray, alpha: float, obs: list[Obstacle]
    ) -> tuple[FloatArray, MPCStatus]:
        cfg = self.config
        prof = self._profile(
            np.repeat(tips[None], _SUBSAMPLES.size, axis=0), _SUBSAMPLES * cfg.dt, obs
        )
        if float(np.min(prof)) >= min(cfg.d_s, float(prof[0])) - _CHECK_TOL:
            return np.zeros_like(tips), MPCStatus.FALLBACK_STOP
        back = self._trocars - tips
        dist = np.linalg.norm(back, axis=1, keepdims=True)
        speed = np.minimum(alpha * cfg.u_max, dist / cfg.dt)
        u = np.where(dist > 1e-12, back / np.maximum(dist, 1e-300) * speed, 0.0)
        return np.asarray(u, dtype=np.float64), MPCStatus.FALLBACK_RETRACT


class _Unsafe(Exception):
    """The solver's first move failed the independent safety check."""
