"""Benchmark of the mpc package on the issue-4 scenario (all figures from one run).

Scene (``mpc._scenario.thesis_scenario``): two arms, dt 0.1 s, u_max 0.03 m/s, tool radius
2.5 mm, obstacle radius 4 mm, d_s 3 mm, two obstacle capsules drifting at 2 mm/s across the
straight paths, goals switching at step 70, alpha 1.0 → 0.5 → 0.8, horizon 20, 160 steps.

Controllers, each run closed loop on the same scene, pinned to one core:

* ``qp``      — ``MPC`` with the linearised swept-clearance QP (PIQP through CasADi);
* ``ipopt``   — ``MPC(solver="ipopt")``, the exact-distance NLP reference;
* ``sampled`` — the QP without the between-sample rows (the baseline that dips below d_s);
* ``qp-graze``/``sampled-graze`` — both without waypoints, so that the arms slide along the
  obstacles and the clearance rows are active (where the between-sample dip shows);
* ``do-mpc``  — do-mpc 5 ``MPC.make_step`` on the same problem (positions, exact norm speed
  limit, exact closed-form capsule distances at every stage and halfway through every interval,
  same waypoints, IPOPT), if installed;
* ``do-mpc-samples`` — the same without the midpoint rows (clearance at the samples only: an
  easier problem than the QP's, shown so that both ratios are on record).

Run: ``.venv/bin/python bench/mpc_bench.py [--steps N]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from mpc import MPC, MPCResult, MPCStatus, Obstacle
from mpc._scenario import Scenario, Trace, simulate, thesis_scenario
from mpc._segment import closest_params


class DoMPCController:
    """do-mpc on the positions part of eq. 4.10, fed the waypoints of an ``MPC``'s planner.

    With ``midpoints`` the clearance is also required halfway through every interval, as the
    IPOPT reference does: the same problem as the QP's, which keeps clearance between samples.
    Without, only the samples are constrained (an easier problem, kept for comparison).
    """

    def __init__(self, scenario: Scenario, midpoints: bool = True) -> None:
        import do_mpc

        from mpc._solvers import casadi, casadi_ops

        ca = casadi()  # the package's one casadi import

        cfg = scenario.config
        self.cfg = cfg
        self.planner = MPC(cfg)  # only its Algorithm 1 waypoints are used
        self.scale = cfg.u_max * cfg.dt
        na, d = cfg.n_arms, cfg.dim
        self.n_obs = len(scenario.obstacles)
        model = do_mpc.model.Model("discrete")
        p = model.set_variable("_x", "p", shape=(na * d, 1))
        u = model.set_variable("_u", "u", shape=(na * d, 1))
        goal = model.set_variable("_tvp", "goal", shape=(na * d, 1))
        alpha = model.set_variable("_tvp", "alpha")
        obs = model.set_variable("_tvp", "obs", shape=(self.n_obs * 2 * d, 1))
        obs_mid = model.set_variable("_tvp", "obs_mid", shape=(self.n_obs * 2 * d, 1))
        model.set_rhs("p", p + u)  # scaled units: one full-speed step is 1
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = cfg.horizon
        mpc.settings.t_step = cfg.dt
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": 1e-8, "ipopt.max_iter": 200,
        }
        cost = ca.sumsqr(p - goal)
        mpc.set_objective(lterm=cost, mterm=cost)
        mpc.set_rterm(u=1e-6)
        ops = casadi_ops()
        r_tool = cfg.tool_radius / self.scale
        d_s = cfg.d_s / self.scale
        radii = [o.capsule.radius / self.scale for o in scenario.obstacles]
        tro = np.asarray(cfg.trocars) / self.scale

        def sqdist(p1: Any, q1: Any, p2: Any, q2: Any) -> Any:
            s, t = closest_params(p1, q1, p2, q2, ops)
            return ca.sumsqr(p1 + s * (q1 - p1) - p2 - t * (q2 - p2))

        # constraints on the successor state x_{k+1} = x_k + u_k at every stage (and on the
        # interval's midpoint x_k + u_k / 2, obstacles at (k + 1/2)·dt)
        points = [("", p + u, obs)] + ([("mid", p + 0.5 * u, obs_mid)] if midpoints else [])
        for a in range(na):
            ua = u[a * d:(a + 1) * d]
            mpc.set_nl_cons(f"speed{a}", ca.sumsqr(ua) - alpha**2, ub=0.0)
            for tag, nxt, ends in points:
                tip = nxt[a * d:(a + 1) * d]
                for h in range(self.n_obs):
                    oa = ends[(2 * h) * d:(2 * h + 1) * d]
                    ob = ends[(2 * h + 1) * d:(2 * h + 2) * d]
                    rr = r_tool + radii[h] + d_s
                    mpc.set_nl_cons(
                        f"obs{tag}{a}_{h}", rr**2 - sqdist(ca.DM(tro[a]), tip, oa, ob), ub=0.0
                    )
                for b in range(a + 1, na):
                    tip_b = nxt[b * d:(b + 1) * d]
                    mpc.set_nl_cons(
                        f"arm{tag}{a}_{b}",
                        (2 * r_tool + d_s) ** 2
                        - sqdist(ca.DM(tro[a]), tip, ca.DM(tro[b]), tip_b),
                        ub=0.0,
                    )
        self._tvp = mpc.get_tvp_template()
        self._now: dict[str, Any] = {
            "goal": np.zeros(na * d), "alpha": 1.0, "obs": list(scenario.obstacles)
        }

        def tvp_fun(t_now: float) -> Any:
            for k in range(cfg.horizon + 1):
                self._tvp["_tvp", k, "goal"] = self._now["goal"]
                self._tvp["_tvp", k, "alpha"] = self._now["alpha"]
                # the constrained states are x_{k+1} and the interval's midpoint
                for name, tk in (("obs", (k + 1) * cfg.dt), ("obs_mid", (k + 0.5) * cfg.dt)):
                    ends = []
                    for o in self._now["obs"]:
                        ends.append(np.add(o.capsule.a, np.multiply(o.velocity_a, tk)))
                        ends.append(np.add(o.capsule.b, np.multiply(o.velocity_b, tk)))
                    self._tvp["_tvp", k, name] = np.concatenate(ends) / self.scale
            return self._tvp

        mpc.set_tvp_fun(tvp_fun)
        mpc.setup()
        self.mpc = mpc
        self._started = False
        self.make_step_times: list[float] = []
        self.make_step_cpu: list[float] = []

    def step(
        self, x: Any, goals: Any, alpha: float, obstacles: Sequence[Obstacle] = ()
    ) -> MPCResult:
        cfg = self.cfg
        d = cfg.dim
        xs = np.asarray(x, dtype=np.float64)
        gs = np.asarray(goals, dtype=np.float64)
        geometry = self.planner._obstacle_arrays(list(obstacles))
        way = self.planner._waypoints(xs[:, :d], gs[:, :d], geometry)
        self._now = {"goal": way.ravel() / self.scale, "alpha": alpha, "obs": list(obstacles)}
        p0 = (xs[:, :d].ravel() / self.scale)[:, None]
        if not self._started:
            self.mpc.x0 = p0
            self.mpc.set_initial_guess()
            self._started = True
        t0, c0 = time.perf_counter(), time.process_time()
        u = np.asarray(self.mpc.make_step(p0)).ravel() * self.scale / cfg.dt
        self.make_step_cpu.append(time.process_time() - c0)
        self.make_step_times.append(time.perf_counter() - t0)
        ok = bool(self.mpc.solver_stats["success"])
        omega, _ = self.planner._theta(xs[:, d], gs[:, d], alpha)
        u_all = np.concatenate([u.reshape(cfg.n_arms, d), omega[:, None]], axis=1)
        return MPCResult(
            u=u_all, predicted=np.repeat(xs[None], cfg.horizon + 1, 0), waypoints=way,
            status=MPCStatus.SOLVED if ok else MPCStatus.FALLBACK_STOP,
            min_clearance=float("nan"), solve_time=self.make_step_times[-1], iterations=0,
            message=str(self.mpc.solver_stats["return_status"]),
        )


class _Timed:
    """Wraps a controller; records each step's wall-clock and CPU (process) time in ms."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.wall: list[float] = []
        self.cpu: list[float] = []

    def step(self, *args: Any) -> MPCResult:
        t0, c0 = time.perf_counter(), time.process_time()
        res: MPCResult = self.inner.step(*args)
        self.cpu.append((time.process_time() - c0) * 1e3)
        self.wall.append((time.perf_counter() - t0) * 1e3)
        return res


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=160)
    parser.add_argument("--no-dompc", action="store_true", help="skip the do-mpc comparison")
    parser.add_argument(
        "--repeat", type=int, default=3,
        help="closed-loop runs per controller, interleaved; the one with the lowest median time "
        "is reported (as timeit does), since other jobs on the machine only ever add time",
    )
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"# mpc benchmark, {args.steps} steps, horizon 20, pinned to one core; "
          f"load average at start {load[0]:.2f} (other jobs slow every row alike)")

    def scene(**kw: Any) -> Scenario:
        return dataclasses.replace(thesis_scenario(**kw), steps=args.steps)

    runs: dict[str, Trace] = {}
    wall: dict[str, np.ndarray] = {}
    cpu: dict[str, np.ndarray] = {}

    best: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def run(name: str, make: Any, scenario: Scenario) -> None:
        ctrl = make()
        timed = _Timed(ctrl)
        tr = simulate(timed, scenario)
        w, c = np.array(timed.wall), np.array(timed.cpu)
        if isinstance(ctrl, DoMPCController):  # time make_step alone, not the planner
            w = np.array(ctrl.make_step_times) * 1e3
            c = np.array(ctrl.make_step_cpu) * 1e3
        if name in runs:  # closed loops are deterministic: every repeat is the same run
            assert np.array_equal(tr.states, runs[name].states), name
        runs[name] = tr
        if name not in best or np.median(w) < np.median(best[name][0]):
            best[name] = (w, c)

    sc = scene()
    simulate(MPC(sc.config), dataclasses.replace(sc, steps=5))  # warm caches (imports, AMD)
    entries: list[tuple[str, Any, Scenario]] = [
        ("qp", lambda: MPC(sc.config), sc),
        ("sampled", lambda: MPC(scene(swept=False).config), scene(swept=False)),
    ]
    for name, swept in (("qp-graze", True), ("sampled-graze", False)):
        graze = scene(swept=swept)
        graze = dataclasses.replace(
            graze, config=dataclasses.replace(graze.config, use_waypoints=False)
        )
        entries.append((name, lambda g=graze: MPC(g.config), graze))
    entries.append(
        ("ipopt", lambda: MPC(scene(solver="ipopt").config), scene(solver="ipopt"))
    )
    if not args.no_dompc:
        try:
            import do_mpc  # noqa: F401
        except ImportError:
            print("do-mpc not installed (pip install 'taskvet[bench]'): comparison skipped")
        else:
            entries.append(("do-mpc", lambda: DoMPCController(sc), sc))
            entries.append(("do-mpc-samples", lambda: DoMPCController(sc, midpoints=False), sc))
    # repeats interleave the controllers, so a change of machine load hits all of them alike
    for _ in range(max(1, args.repeat)):
        for name, make, scenario in entries:
            run(name, make, scenario)
    for name, (w, c) in best.items():
        wall[name], cpu[name] = w, c
    d_s = sc.config.d_s
    print(f"times per step in ms, best of {args.repeat} closed-loop runs per controller; wall =")
    print("perf_counter, cpu = process_time (excludes time the OS gave to other jobs); do-mpc")
    print("rows time make_step alone")
    print(f"{'controller':<14} {'wall med':>8} {'wall p95':>8} {'cpu med':>8} {'cpu p95':>8} "
          f"{'clr smp mm':>10} {'clr betw mm':>11} {'|u|/(a umax)':>12} {'goal err m':>10} "
          f"{'fallbk':>6}")
    for name, tr in runs.items():
        w, c = wall[name], cpu[name]
        fb = sum(not r.status.ok for r in tr.results)
        print(f"{name:<14} {np.median(w):>8.3f} {np.percentile(w, 95):>8.3f} "
              f"{np.median(c):>8.3f} {np.percentile(c, 95):>8.3f} "
              f"{tr.clearance_sampled * 1e3:>10.4f} {tr.clearance_between * 1e3:>11.4f} "
              f"{tr.speed_ratio:>12.6f} {tr.goal_error.max():>10.1e} {fb:>6d}")
    qp = runs["qp"]
    print()
    for kind, tab in (("wall", wall), ("cpu", cpu)):
        med = float(np.median(tab["qp"]))
        line = (f"[{kind}] qp median {med:.3f} ms (bar 2), p95 "
                f"{np.percentile(tab['qp'], 95):.3f} ms (bar 4); speed-up vs IPOPT "
                f"{np.median(tab['ipopt']) / med:.1f}x")
        if "do-mpc" in tab:
            line += (f", vs do-mpc make_step {np.median(tab['do-mpc']) / med:.1f}x (bar 10; "
                     f"{np.median(tab['do-mpc-samples']) / med:.1f}x vs its samples-only form)")
        print(line)
    viol = sum(v < d_s - 1e-9 for v in (qp.clearance_sampled, qp.clearance_between))
    dip = max(0.0, d_s - runs["sampled-graze"].clearance_between) * 1e3
    dip_qp = max(0.0, d_s - runs["qp-graze"].clearance_between) * 1e3
    print(f"qp clearance violations (sampled, between): {viol}; grazing scene: sampled-only "
          f"baseline dips {dip:.3f} mm below d_s between samples, swept qp {dip_qp:.3f} mm")
    ref = runs["ipopt"]
    final = np.abs(qp.states[-1] - ref.states[-1]).max()
    path = np.abs(qp.states - ref.states).max() * 1e3
    print(f"closed loop vs IPOPT: final state max diff {final:.2e} m, path max diff {path:.2f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
