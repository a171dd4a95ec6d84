"""The MPC of eq. 4.10: a linearised sparse QP (PIQP) or the exact NLP (IPOPT)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from mpc._arrays import FloatArray
from mpc._segment import segment_closest
from mpc._speed import speed_zonotope
from mpc._types import MPCConfig, MPCInputError, MPCResult, MPCStatus, Obstacle
from mpc._waypoints import waypoint_arrays

__all__ = ["MPC"]

_CHECK_TOL = 1e-7  # metres: accepted solver round-off on the safety check of the first move
_SUBSAMPLES = np.linspace(0.0, 1.0, 9)
_ROW_BLOCK = 10  # collision rows are switched off in blocks of this many intervals (coarse:
# each new set of kept rows costs a pattern build of about 1 ms)
_PATTERN_CACHE = 64  # QP sparsity patterns kept (each costs about 1 ms to build)


def _rotations(vertex: FloatArray, dirs: FloatArray) -> FloatArray:
    """Rotations (..., d, d) taking the unit ``vertex`` to the directions ``dirs``.

    The least rotation (about ``vertex × u``); a (nearly) zero direction gets the identity.
    Written elementwise, without cross products: it runs for every interval of every QP.
    """
    d = vertex.shape[0]
    norm = np.sqrt(np.sum(dirs * dirs, axis=-1))
    small = norm < 1e-6
    u = np.where(small[..., None], vertex, dirs / np.where(small, 1.0, norm)[..., None])
    out = np.empty((*dirs.shape, d))
    if d == 2:  # cos and sin of the angle from vertex to u
        c = u[..., 0] * vertex[0] + u[..., 1] * vertex[1]
        s = vertex[0] * u[..., 1] - vertex[1] * u[..., 0]
        out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
        return out
    v0, v1, v2 = (float(x) for x in vertex)
    ux, uy, uz = u[..., 0], u[..., 1], u[..., 2]
    w0, w1, w2 = v1 * uz - v2 * uy, v2 * ux - v0 * uz, v0 * uy - v1 * ux  # vertex × u
    c = v0 * ux + v1 * uy + v2 * uz
    opposite = c < -1.0 + 1e-12
    f = 1.0 / np.where(opposite, 1.0, 1.0 + c)  # R = c I + [w]x + w wᵀ / (1 + c)
    out[..., 0, 0] = c + f * w0 * w0
    out[..., 1, 1] = c + f * w1 * w1
    out[..., 2, 2] = c + f * w2 * w2
    out[..., 0, 1], out[..., 1, 0] = f * w0 * w1 - w2, f * w0 * w1 + w2
    out[..., 0, 2], out[..., 2, 0] = f * w0 * w2 + w1, f * w0 * w2 - w1
    out[..., 1, 2], out[..., 2, 1] = f * w1 * w2 - w0, f * w1 * w2 + w0
    if np.any(opposite):  # half turn about an axis perpendicular to the vertex
        perp = np.cross(vertex, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(vertex, [0.0, 1.0, 0.0])
        perp /= np.linalg.norm(perp)
        out[opposite] = 2.0 * np.outer(perp, perp) - np.eye(3)
    return out


def _arm_pairs(n_arms: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """The arm pairs (a, b), a < b, as two index arrays: the order of every pair column."""
    pairs = [(a, b) for a in range(n_arms) for b in range(a + 1, n_arms)]
    return (np.array([a for a, _ in pairs], dtype=np.int64),
            np.array([b for _, b in pairs], dtype=np.int64))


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
    """Fixed sparsity of the linearised QP for one set of needed collision rows (cached).

    Variables, stage by stage: ``[x_k, w_k, s_k, c_k]`` for k < N, then ``x_N``: ``x_k`` the
    tip positions of all arms, ``w_k`` the zonotope coordinates of interval k's move
    (``x_{k+1} = x_k + R_k G w_k``, the speed limit being the box ``|w| <= α``), ``s_k`` the
    interval's collision slack and ``c_k`` one separating-plane offset per arm pair. Rows, by
    kind, each kind a block with a fixed number of entries per row: the gaps, then interval
    k's collision rows at its end ``x_{k+1}`` and, when ``swept``, at its start ``x_k``
    (obstacle rows from k = 1: x_0 is fixed). Collision rows bind positions directly, so none
    repeats the move variables.

    ``obs_first[a, h]`` and ``pair_first[p]`` are the first intervals whose rows are kept for
    arm a and obstacle h, and for arm pair p: earlier intervals cannot be reached within the
    speed limit (see :meth:`MPC._first_rows`). The value and bound arrays are allocated once;
    a solve only writes the entries that change, gathering them with the ``*_index`` arrays
    (flat indices into (N, n_arms, n_obs) and (N, n_pairs)).
    """

    def __init__(
        self, cfg: MPCConfig, n_obs: int, obs_first: npt.NDArray[np.int64],
        pair_first: npt.NDArray[np.int64],
    ) -> None:
        from mpc._solvers import SparseQP

        self.n_obs = n_obs
        blocks = self._blocks(cfg, n_obs, obs_first, pair_first)
        self._assemble(cfg, blocks, SparseQP)
        self._cost(cfg)

    def _blocks(
        self, cfg: MPCConfig, n_obs: int, obs_first: npt.NDArray[np.int64],
        pair_first: npt.NDArray[np.int64],
    ) -> dict[str, Any]:
        """The column layout of the QP and, per row block, the columns of every row."""
        na, d, big_n = cfg.n_arms, cfg.dim, cfg.horizon
        m = cfg.speed_generators
        ia, ib = _arm_pairs(na)
        npair = len(ia)
        self.has_pairs = npair > 0
        nx = na * d
        stride = nx + na * m + 1 + npair
        self.nx, self.stride, self.s_col = nx, stride, nx + na * m
        self.n = big_n * stride + nx
        k = np.arange(big_n)
        arm = np.arange(na)
        coord = np.arange(d)

        def x(kk: Any, a: Any) -> Any:  # (..., d) columns of arm a's position at stage kk
            return (np.asarray(kk) * stride + np.asarray(a) * d)[..., None] + coord

        def slack(kk: Any) -> Any:
            return np.asarray(kk) * stride + self.s_col

        # kept rows: (interval, arm, obstacle) and (interval, pair), interval-major
        kk, aa, hh = np.meshgrid(k, arm, np.arange(n_obs), indexing="ij")
        keep = kk >= obs_first[None]
        obs_k, obs_a, obs_h = kk[keep], aa[keep], hh[keep]
        kp, pp = np.meshgrid(k, np.arange(npair), indexing="ij")
        keep_p = kp >= pair_first[None]
        pair_k, pair_p = kp[keep_p], pp[keep_p]
        self.index: dict[str, Any] = {}
        blocks: dict[str, Any] = {}
        # gaps: x_k[a, j] + (R G)[a, j, :] · w_k[a] − x_{k+1}[a, j] = 0, rows (k, a, j)
        w = (k[:, None] * stride + nx)[:, :, None] + (arm[:, None] * m + np.arange(m))[None]
        blocks["gap"] = np.concatenate([
            x(k[:, None], arm[None])[..., None],
            np.broadcast_to(w[:, :, None, :], (big_n, na, d, m)),
            x(k[:, None] + 1, arm[None])[..., None],
        ], axis=3)
        sides = [("end", 1)] + ([("start", 0)] if cfg.swept else [])
        for side, shift in sides:
            sel = obs_k >= 1 if side == "start" else np.ones(obs_k.size, dtype=bool)
            if sel.any():  # n · x[a] + s_k ≥ bound
                ks = obs_k[sel]
                blocks["obs_" + side] = np.concatenate(
                    [x(ks + shift, obs_a[sel]), slack(ks)[:, None]], axis=1
                )
                self.index["obs_" + side] = (ks * na + obs_a[sel]) * n_obs + obs_h[sel]
            if pair_k.size:  # n · x[a] + s_k − c ≥ half and −n · x[b] + s_k + c ≥ half
                c_col = slack(pair_k) + 1 + pair_p
                s_c = np.stack([slack(pair_k), c_col], axis=1)
                blocks["pair_" + side] = np.stack([
                    np.concatenate([x(pair_k + shift, ia[pair_p]), s_c], axis=1),
                    np.concatenate([x(pair_k + shift, ib[pair_p]), s_c], axis=1),
                ], axis=1)
                self.index["pair_" + side] = pair_k * npair + pair_p
        return blocks

    def _assemble(self, cfg: MPCConfig, blocks: dict[str, Any], qp_type: Any) -> None:
        """The constraint matrix's pattern, its value views per block, and the row bounds."""
        nx, d, big_n = self.nx, cfg.dim, cfg.horizon
        rows: list[Any] = []
        cols: list[Any] = []
        spans: list[tuple[int, int, tuple[int, ...]]] = []
        start = 0
        for c in blocks.values():
            per_row = c.shape[-1]
            count = c.size // per_row
            rows.append(np.repeat(np.arange(start, start + count), per_row))
            cols.append(c.ravel())
            spans.append((start, count, c.shape))
            start += count
        self.m = start
        self.qp = qp_type(self.n, self.m, np.concatenate(rows), np.concatenate(cols))
        self.values = np.zeros(sum(int(np.prod(s)) for _, _, s in spans))
        self.lba = np.zeros(self.m)
        self.uba = np.full(self.m, np.inf)
        self.uba[: big_n * nx] = 0.0  # the gaps are equalities
        self.views: dict[str, Any] = {}
        self.bounds: dict[str, Any] = {}
        offset = 0
        for name, (row0, count, shape) in zip(blocks, spans, strict=True):
            size = int(np.prod(shape))
            self.views[name] = self.values[offset:offset + size].reshape(shape)
            self.bounds[name] = self.lba[row0:row0 + count].reshape(shape[:-1])
            offset += size
        gap = self.views["gap"]
        gap[..., 0], gap[..., -1] = 1.0, -1.0
        # each tip half the arm–arm clearance from the plane (scaled units, as every row)
        self.half = 0.5 * (2.0 * cfg.tool_radius + cfg.d_s) / (cfg.u_max * cfg.dt)
        for name, v in self.views.items():
            if name.startswith("obs_"):
                v[:, d] = 1.0
            elif name.startswith("pair_"):
                v[:, :, d] = 1.0
                v[:, 0, d + 1], v[:, 1, d + 1] = -1.0, 1.0
                self.bounds[name][:] = self.half

    def _cost(self, cfg: MPCConfig) -> None:
        big_n, nx, stride = cfg.horizon, self.nx, self.stride
        # cost ½ Σ_{k≥1} 2|x_k − g|² + ρ Σ s_k, a tiny regularisation of everything else
        h = np.full((big_n + 1, stride), 1e-6)
        h[1:, :nx] = 2.0
        self.h = h.ravel()[: self.n].copy()
        self.q = np.zeros((big_n + 1, stride))
        self.q[:big_n, self.s_col] = cfg.slack_weight
        self.lbx = np.full((big_n + 1, stride), -np.inf)
        self.ubx = np.full((big_n + 1, stride), np.inf)
        self.lbx[:big_n, self.s_col] = 0.0
        self.ubx[0, self.s_col] = 0.0  # the first move is hard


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
    replaced by an inscribed zonotope: each move is ``R G w`` with the box ``|w| <= α``, ``R``
    turning the zonotope's far vertex along the previous plan's motion, so the speed limit
    costs bounds, not rows. Collision rows after the first move carry a heavily weighted L1
    slack (the plan may be relaxed in the future, status ``RELAXED``); the first move's rows
    are hard and the first move is checked once more on sub-samples with the exact distance.
    A jump of the goal or of alpha re-linearises and solves a second QP. Collision rows that
    no plan within the speed limit can reach (a far obstacle, early in the horizon) are left
    out; the sparsity patterns are cached per set of kept rows.
    """

    def __init__(self, config: MPCConfig) -> None:
        if not isinstance(config, MPCConfig):
            raise MPCInputError(f"MPC needs an MPCConfig, got {config!r}")
        from mpc._solvers import casadi

        casadi()  # fail early, with the install hint, when the extra is missing
        self.config = config
        self._scale = config.u_max * config.dt  # internal length unit: one full-speed step
        self._trocars = np.asarray(config.trocars, dtype=np.float64)
        self._generators, _, self._vertex = speed_zonotope(config.dim, config.speed_generators)
        self._patterns: dict[tuple[int, bytes, bytes], _QPPattern] = {}
        self._pair_index = _arm_pairs(config.n_arms)
        self._references: dict[int, Any] = {}
        steps = np.arange(config.horizon, dtype=np.float64)
        self._t_mid = (steps + 0.5) * config.dt  # interval midpoints (linearisation, swept)
        self._t_end = (steps + 1.0) * config.dt
        self._t_ends = np.stack([steps * config.dt, self._t_end], axis=1)  # (N, 2)
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan, waypoint latches and solver state."""
        self._prev: FloatArray | None = None  # scaled positions (N+1, n_arms, dim)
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
        alpha_ahead: npt.ArrayLike | None = None,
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
        alpha_ahead
            Optional predicted confidence per interval of the horizon (``horizon`` values in
            [0, 1], e.g. a look-ahead action segmenter's): interval ``k`` of the plan is bounded
            by ``alpha_ahead[k] · u_max`` instead of holding ``alpha`` over the horizon (QP
            solver only). The command applied now is still clipped to ``alpha · u_max``.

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
        alphas = self._alphas(alpha, alpha_ahead)
        d = cfg.dim
        tips, goal_pos = xs[:, :d], gs[:, :d]
        self._goal_jumped = self._prev_raw_goal is None or bool(
            np.max(np.linalg.norm(goal_pos - self._prev_raw_goal, axis=1)) > cfg.jump_tolerance
        )
        self._prev_raw_goal = goal_pos.copy()
        geometry = self._obstacle_arrays(obs)
        waypoints = (
            self._waypoints(tips, goal_pos, geometry) if cfg.use_waypoints else goal_pos.copy()
        )
        omega, theta_path = self._theta(xs[:, d], gs[:, d], alpha)
        try:
            plan, iters, slack, msg = self._solve_positions(tips, waypoints, alphas, geometry)
            status = MPCStatus.RELAXED if slack > 1e-6 else MPCStatus.SOLVED
            u_lin = (plan[1] - plan[0]) / cfg.dt
            u_lin = self._clip_speed(u_lin, alpha)
            plan[1] = plan[0] + cfg.dt * u_lin
            unsafe, min_clearance = self._check(plan, geometry)
            if unsafe:
                raise _Unsafe(unsafe)
        except Exception as exc:  # never raise for a hard situation; fall back
            self._prev = None
            self._patterns.clear()
            self._references.clear()
            u_lin, status = self._fallback(tips, alpha, geometry)
            plan = np.repeat((tips + cfg.dt * u_lin)[None], cfg.horizon + 1, axis=0)
            plan[0] = tips
            iters, msg = 0, f"fallback after: {exc}"
            _, min_clearance = self._check(plan, geometry)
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
    def _alphas(self, alpha: float, ahead: npt.ArrayLike | None) -> FloatArray:
        """The speed bound of every interval of the horizon: alpha held, or the prediction."""
        n = self.config.horizon
        if ahead is None:
            return np.full(n, alpha)
        if self.config.solver != "piqp":
            raise MPCInputError("alpha_ahead needs the QP solver (MPCConfig.solver='piqp')")
        try:
            out = np.asarray(ahead, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise MPCInputError(f"alpha_ahead must be {n} numbers in [0, 1] ({exc})") from None
        if out.shape != (n,) or not np.all(np.isfinite(out)) or out.min() < 0 or out.max() > 1:
            raise MPCInputError(
                f"alpha_ahead must be {n} finite numbers in [0, 1] (one per interval of the "
                f"horizon), got shape {out.shape}"
            )
        return out

    def _waypoints(
        self, tips: FloatArray, goals: FloatArray, geometry: tuple[FloatArray, ...]
    ) -> FloatArray:
        cfg = self.config
        out = goals.copy()
        oa, ob, _, _, rad = geometry
        nh = rad.size
        # the arms planned before arm i are obstacles to it: first come, first served
        ends_a = np.concatenate([oa, self._trocars])
        ends_b = np.concatenate([ob, tips])
        radii = np.concatenate([rad, np.full(cfg.n_arms, cfg.tool_radius)])
        for i in range(cfg.n_arms):
            prev_goal = self._latch_goal[i]
            if prev_goal is None or np.linalg.norm(goals[i] - prev_goal) > cfg.jump_tolerance:
                self._latched[i] = False
                self._latch_goal[i] = goals[i].copy()
            if np.linalg.norm(goals[i] - tips[i]) <= cfg.waypoint_tolerance:
                self._latched[i] = True  # at the goal already: nothing to plan around
            if not self._latched[i]:
                w = waypoint_arrays(
                    self._trocars[i], tips[i], cfg.tool_radius, goals[i], ends_a[: nh + i],
                    ends_b[: nh + i], radii[: nh + i], d_s=cfg.d_s, margin=cfg.waypoint_margin,
                    samples=cfg.escape_samples,
                )
                if np.linalg.norm(w - goals[i]) > 1e-12 and (
                    np.linalg.norm(w - tips[i]) <= cfg.waypoint_tolerance
                ):
                    self._latched[i] = True  # waypoint reached: head for the goal
                else:
                    out[i] = w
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
        """Obstacle ends, end velocities (n, dim) and radii (n,), in metres."""
        d = self.config.dim
        if not obs:
            z = np.zeros((0, d))
            return z, z, z, z, np.zeros(0)
        ends = np.array([(o.capsule.a, o.capsule.b, o.velocity_a, o.velocity_b) for o in obs])
        r = np.array([o.capsule.radius for o in obs])
        return ends[:, 0], ends[:, 1], ends[:, 2], ends[:, 3], r

    def _solve_positions(
        self, tips: FloatArray, goals: FloatArray, alphas: FloatArray,
        geometry: tuple[FloatArray, ...],
    ) -> tuple[FloatArray, int, float, str]:
        cfg = self.config
        alpha = float(alphas[0])
        s = self._scale
        p0 = tips / s
        g = goals / s
        if self._prev is None:
            guess = np.repeat(p0[None], cfg.horizon + 1, axis=0)
            jump = True
        else:
            guess = np.concatenate([self._prev[1:], self._prev[-1:]], axis=0)
            guess[0] = p0
            # a jump: the supervisor's goal moved or alpha changed. A waypoint switch is not
            # one: the plan it inherits is still feasible, and the next step re-linearises
            jump = self._goal_jumped or abs(alpha - self._prev_alpha) > 1e-9
        arrays = tuple(v / s for v in geometry)
        if cfg.solver == "ipopt":
            plan, iters, ok, msg = self._solve_ipopt(p0, g, alpha, arrays, guess)
            slack = 0.0
        else:
            iters = 0
            plan, slack, ok, msg = guess, 0.0, True, ""
            for _ in range(2 if jump else 1):
                plan, slack, ok, msg = self._solve_qp(p0, g, alphas, arrays, plan)
                iters += 1
                if not ok:
                    break
        if not ok:
            raise RuntimeError(f"solver failed: {msg}")
        self._prev = plan
        self._prev_alpha = alpha
        return plan * s, iters, slack * s, msg

    def _first_rows(
        self, now: FloatArray, alphas: FloatArray | float, arrays: tuple[FloatArray, ...]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """First interval whose collision rows can bind, per (arm, obstacle) and arm pair.

        ``now`` holds the current shafts' axis distances, in :meth:`_shafts_closest`'s column
        order (scaled units).

        Within the speed limit a tip moves at most α_k (scaled units) in interval k and every
        point of its shaft at most as far (the trocar is fixed); an obstacle's axis moves at
        most its faster end's speed times t. So until its first interval whose distance bound
        ``now − reach − drift`` falls below the needed clearance, a pair cannot come close,
        whatever the QP plans, and its rows are left out (in blocks of ``_ROW_BLOCK``).
        """
        cfg = self.config
        _, _, va, vb, rad = arrays
        na, nh, big_n = cfg.n_arms, rad.size, cfg.horizon
        per = np.broadcast_to(np.asarray(alphas, dtype=np.float64), (big_n,))
        reach = np.cumsum(per) + 1e-6  # (N,), with room for round-off
        drift = np.maximum(np.linalg.norm(va, axis=1), np.linalg.norm(vb, axis=1))  # (nh,)
        need = self._surfaces(rad, self._scale) + cfg.d_s / self._scale
        free_obs = (now[: na * nh].reshape(1, na, nh) - reach[:, None, None]
                    - drift * self._t_end[:, None, None] - need[: na * nh].reshape(na, nh))
        free_pair = now[na * nh:][None] - 2.0 * reach[:, None] - need[na * nh:]

        def first(free: FloatArray) -> npt.NDArray[np.int64]:
            binds = free <= 0.0  # (N, ...): a suffix in k, since reach and drift grow with k
            k0 = np.where(binds.any(axis=0), binds.argmax(axis=0), big_n)
            return np.asarray(k0 // _ROW_BLOCK * _ROW_BLOCK, dtype=np.int64)

        return first(free_obs), first(free_pair)

    def _solve_qp(
        self, p0: FloatArray, g: FloatArray, alphas: FloatArray, arrays: tuple[FloatArray, ...],
        lin: FloatArray,
    ) -> tuple[FloatArray, float, bool, str]:
        cfg = self.config
        oa, ob, va, vb, _ = arrays
        big_n = cfg.horizon
        if cfg.swept:
            tips_lin = 0.5 * (lin[:-1] + lin[1:])
            t_lin = self._t_mid
        else:
            tips_lin = lin[1:]
            t_lin = self._t_end
        # closest points of every shaft pair at the linearisation (one batched closed form);
        # arm pairs at interval 0 use the actual shafts: x_0 is certified too
        # (and, as a last row, at the current shafts for the reachability bound)
        oa_t = oa + t_lin[:, None, None] * va
        ob_t = ob + t_lin[:, None, None] * vb
        pair_lin = tips_lin.copy()
        if cfg.swept:
            pair_lin[0] = lin[0]
        dist, x1, x2 = self._shafts_closest(
            self._trocars / self._scale, np.concatenate([tips_lin, p0[None]]),
            np.concatenate([oa_t, oa[None]]), np.concatenate([ob_t, ob[None]]),
            np.concatenate([pair_lin, p0[None]]),
        )
        pat = self._pattern(oa.shape[0], *self._first_rows(dist[big_n], alphas, arrays))
        pat.q[1:, : pat.nx] = -2.0 * g.ravel()
        # gaps: the zonotope of each move, rotated so that its far vertex follows the plan
        rot = _rotations(self._vertex, lin[1:] - lin[:-1])  # (N, na, d, d)
        np.matmul(rot, self._generators, out=pat.views["gap"][..., 1:-1])
        ia, ib = self._pair_index
        alt = np.concatenate([
            (tips_lin[:, :, None] - 0.5 * (oa_t + ob_t)[:, None]).reshape(
                big_n, cfg.n_arms * oa.shape[0], cfg.dim),
            pair_lin[:, ia] - pair_lin[:, ib],
        ], axis=1)
        normals = _unit_normals(x1[:big_n], x2[:big_n], dist[:big_n], alt)  # (N, na·nh + P, d)
        self._set_obstacle_rows(pat, normals, arrays)
        self._set_pair_rows(pat, normals, p0)
        lbx, ubx = pat.lbx, pat.ubx
        lbx[0, : pat.nx] = ubx[0, : pat.nx] = p0.ravel()
        lbx[:big_n, pat.nx:pat.s_col] = -alphas[:, None]
        ubx[:big_n, pat.nx:pat.s_col] = alphas[:, None]
        z, ok, msg = pat.qp.solve(
            pat.h, pat.q.ravel()[: pat.n], pat.values, pat.lba, pat.uba,
            lbx.ravel()[: pat.n], ubx.ravel()[: pat.n],
        )
        if not ok or not np.all(np.isfinite(z)):
            return lin, 0.0, False, msg
        return self._unpack(z, pat, p0), float(np.max(z[pat.s_col: big_n * pat.stride:
                                                          pat.stride])), True, msg

    def _pattern(
        self, nh: int, obs_first: npt.NDArray[np.int64], pair_first: npt.NDArray[np.int64],
    ) -> _QPPattern:
        """The QP's sparsity pattern for these row sets, from the cache when it was built."""
        key = (nh, obs_first.tobytes(), pair_first.tobytes())
        pat = self._patterns.get(key)
        if pat is None:
            if len(self._patterns) >= _PATTERN_CACHE:
                self._patterns.pop(next(iter(self._patterns)))  # the oldest
            pat = self._patterns[key] = _QPPattern(self.config, nh, obs_first, pair_first)
        return pat

    def _set_obstacle_rows(
        self, pat: _QPPattern, normals: FloatArray, arrays: tuple[FloatArray, ...],
    ) -> None:
        """Arm–obstacle rows: the plane through the obstacle's support over the interval."""
        cfg = self.config
        oa, ob, va, vb, rad = arrays
        na, nh, d, big_n = cfg.n_arms, oa.shape[0], cfg.dim, cfg.horizon
        if not nh:
            return
        n = normals[:, : na * nh].reshape(big_n, na, nh, d)
        # the obstacle moves linearly, so its support over the interval is at an end
        times = self._t_ends if cfg.swept else self._t_end[:, None]  # (N, T)
        ends = np.concatenate([oa + times[:, :, None, None] * va,
                               ob + times[:, :, None, None] * vb], axis=1)  # (N, 2T, nh, d)
        c = np.max(np.einsum("kahd,kphd->kahp", n, ends), axis=3)
        need = self._surfaces(rad, self._scale)[: na * nh].reshape(na, nh) + cfg.d_s / self._scale
        bound = (c + need).ravel()
        n_rows = n.reshape(-1, d)
        for name in ("obs_end", "obs_start"):
            if name in pat.views:
                idx = pat.index[name]
                pat.views[name][:, :d] = n_rows[idx]
                pat.bounds[name][:] = bound[idx]

    def _set_pair_rows(self, pat: _QPPattern, normals: FloatArray, p0: FloatArray) -> None:
        """Arm–arm rows: a separating plane per interval and pair.

        The plane n·y = c has a free offset c per interval and pair: tip a on n·y ≥ c + R/2,
        tip b on n·y ≤ c − R/2 (the offset settles where the two arms' costs balance; the
        trocar ends are left to the exact check of the first move, a fixed trocar on the plane
        would freeze the shaft's rotation about it).
        """
        if not pat.has_pairs:
            return
        cfg = self.config
        d = cfg.dim
        n = normals[:, cfg.n_arms * pat.n_obs:]  # (N, P, d)
        n_rows = n.reshape(-1, d)
        for name in ("pair_end", "pair_start"):
            if name in pat.views:
                idx = pat.index[name]
                pat.views[name][:, 0, :d] = n_rows[idx]
                pat.views[name][:, 1, :d] = -n_rows[idx]
        if "pair_start" in pat.views:  # stage 0: never ask more than the shafts already have
            ia, ib = self._pair_index
            idx = pat.index["pair_start"]
            first = idx < len(ia)
            p = idx[first]
            gap0 = 0.5 * np.einsum("pd,pd->p", n[0, p], p0[ia[p]] - p0[ib[p]])
            pat.bounds["pair_start"][first] = np.minimum(pat.half, gap0)[:, None]

    def _unpack(self, z: FloatArray, pat: _QPPattern, p0: FloatArray) -> FloatArray:
        """The plan (N + 1, arms, dim) from the QP's solution vector, starting at ``p0``."""
        cfg = self.config
        big_n, nx, stride = cfg.horizon, pat.nx, pat.stride
        flat = np.empty((big_n + 1, nx))
        flat[:big_n] = z[: big_n * stride].reshape(big_n, stride)[:, :nx]
        flat[big_n] = z[big_n * stride:]
        plan = flat.reshape(big_n + 1, cfg.n_arms, cfg.dim)
        plan[0] = p0
        return plan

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

    def _shafts_closest(
        self, tro: FloatArray, tips: FloatArray, oa_t: FloatArray, ob_t: FloatArray,
        pair_tips: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Closest points of each shaft to each obstacle and to each later arm, in one call.

        ``tips`` (S, n_arms, dim), obstacle ends ``oa_t``/``ob_t`` (S, n_obs, dim) at the S
        instants (``pair_tips`` for the arm pairs, default ``tips``); returns
        ``(distance, x1, x2)`` over ``n_arms·n_obs`` arm–obstacle columns (arm-major)
        followed by one column per arm pair.
        """
        pt = tips if pair_tips is None else pair_tips
        s_count = tips.shape[0]
        nh = oa_t.shape[1]
        ia, ib = self._pair_index
        # (gathers over np.broadcast_to/np.tile: this runs several times a step)
        arm_of = np.repeat(np.arange(len(tro)), nh)  # column -> arm, obstacle
        obs_of = np.arange(len(tro) * nh) % max(nh, 1)
        p1 = np.concatenate([tro[arm_of], tro[ia]])[None]
        q1 = np.concatenate([tips[:, arm_of], pt[:, ia]], axis=1)
        p2 = np.concatenate([oa_t[:, obs_of], np.repeat(tro[ib][None], s_count, axis=0)], axis=1)
        q2 = np.concatenate([ob_t[:, obs_of], pt[:, ib]], axis=1)
        return segment_closest(p1, q1, p2, q2)

    def _profile(
        self, tips: FloatArray, times: FloatArray, geometry: tuple[FloatArray, ...]
    ) -> FloatArray:
        """Smallest clearance (arm–obstacle and arm–arm) for tips (S, n_arms, dim) at times (S,)."""
        cfg = self.config
        oa, ob, va, vb, r = geometry
        if not r.size and cfg.n_arms == 1:
            return np.full(tips.shape[0], math.inf)
        tt = times[:, None, None]
        dist, _, _ = self._shafts_closest(self._trocars, tips, oa + tt * va, ob + tt * vb)
        return np.asarray(np.min(dist - self._surfaces(r), axis=1), dtype=np.float64)

    def _surfaces(self, radii: FloatArray, unit: float = 1.0) -> FloatArray:
        """Axis distance at which each :meth:`_shafts_closest` column touches.

        Arm–obstacle columns: the tool's and the obstacle's radii; arm–arm: two tool radii.
        ``radii`` (the obstacles') and the result are in metres / ``unit``.
        """
        r_tool = self.config.tool_radius / unit
        return np.concatenate([np.tile(radii + r_tool, self.config.n_arms),
                               np.full(len(self._pair_index[0]), 2.0 * r_tool)])

    def _check(self, plan: FloatArray, geometry: tuple[FloatArray, ...]) -> tuple[str, float]:
        """Safety check of the first move (sub-sampled) and the plan's smallest clearance."""
        cfg = self.config
        fr = _SUBSAMPLES if cfg.swept else np.array([0.0, 1.0])
        sub = (1.0 - fr)[:, None, None] * plan[0][None] + fr[:, None, None] * plan[1][None]
        horizon = np.arange(1, plan.shape[0], dtype=np.float64) * cfg.dt
        prof = self._profile(
            np.concatenate([sub, plan[1:]]), np.concatenate([fr * cfg.dt, horizon]), geometry
        )
        before, first = float(prof[0]), float(np.min(prof[1:fr.size]))
        min_clearance = float(np.min(prof[fr.size:]))
        if first < cfg.d_s - _CHECK_TOL and not (
            before < cfg.d_s - _CHECK_TOL and first >= before - _CHECK_TOL
        ):  # (already too close is accepted when the move does not make it worse)
            return f"first move would leave {first:.6g} m clearance < d_s", min_clearance
        return "", min_clearance

    def _fallback(
        self, tips: FloatArray, alpha: float, geometry: tuple[FloatArray, ...]
    ) -> tuple[FloatArray, MPCStatus]:
        cfg = self.config
        prof = self._profile(
            np.repeat(tips[None], _SUBSAMPLES.size, axis=0), _SUBSAMPLES * cfg.dt, geometry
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
