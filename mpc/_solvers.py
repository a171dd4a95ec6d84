"""CasADi back ends (the only module that imports ``casadi``, lazily).

* :class:`SparseQP` — a fixed-sparsity QP through ``casadi.conic`` with PIQP.
* :class:`IpoptReference` — the exact formulation of eq. 4.10 (closed-form segment distance,
  exact norm speed limit) through ``casadi.nlpsol`` with IPOPT, used as the reference.
"""

from __future__ import annotations

from types import ModuleType, SimpleNamespace
from typing import Any

import numpy as np

from mpc._arrays import FloatArray
from mpc._segment import closest_params
from mpc._types import MissingExtraError

_CASADI: ModuleType | None = None


def casadi() -> ModuleType:
    """The casadi module, imported on first use."""
    global _CASADI
    if _CASADI is None:
        try:
            import casadi as ca
        except ImportError as exc:  # pragma: no cover - exercised only without the extra
            raise MissingExtraError("mpc needs casadi", "mpc") from exc
        _CASADI = ca
    return _CASADI


def casadi_ops() -> Any:
    """Namespace for :func:`mpc._segment.closest_params` over CasADi expressions."""
    ca = casadi()
    return SimpleNamespace(
        dot=ca.dot,
        clip=lambda x: ca.fmin(ca.fmax(x, 0.0), 1.0),
        where=ca.if_else,
        maximum=ca.fmax,
    )


class SparseQP:
    """``min ½ zᵀ diag(h) z + qᵀz  s.t.  lba ≤ A z ≤ uba, lbx ≤ z ≤ ubx`` with fixed sparsity.

    ``rows``/``cols`` give the structural non-zeros of ``A`` in the order the caller supplies
    their values; they are permuted once into CasADi's column-compressed order. The solver is
    wrapped in a CasADi function called through ``Function.buffer`` so that numpy arrays are
    passed without per-element conversion. A row whose two bounds are infinite is dropped by
    casadi's PIQP interface before the solve, so callers switch rows off that way.
    """

    def __init__(self, n: int, m: int, rows: Any, cols: Any) -> None:
        ca = casadi()
        self.n, self.m = n, m
        order = np.lexsort((rows, cols))
        self._order = order
        r = [int(v) for v in rows[order]]
        c = [int(v) for v in cols[order]]
        a_sp = ca.Sparsity.triplet(m, n, r, c)
        if a_sp.nnz() != len(r):
            raise ValueError("duplicate entries in the QP constraint pattern")
        h_sp = ca.Sparsity.diag(n)
        # HPIPM was tried too: the BLASFEO inside casadi's wheels is the generic (no AVX)
        # build, and HPIPM needed 15-30 iterations of about 0.1 ms each on this problem
        opts: dict[str, Any] = {
            "error_on_fail": False,
            "piqp": {"verbose": False, "eps_abs": 1e-8, "eps_rel": 1e-9, "max_iter": 100,
                     "kkt_solver": "sparse_ldlt_cond"},
        }
        solver = ca.conic("mpc_qp", "piqp", {"h": h_sp, "a": a_sp}, opts)
        self._solver = solver
        names = list(solver.name_in())
        self._slots = [names.index(k) for k in ("h", "g", "a", "lba", "uba", "lbx", "ubx")]
        self._buf, self._eval = solver.buffer()
        # every argument and result gets its own live array (raw pointers are kept by casadi)
        self._zeros = {i: np.zeros(max(solver.nnz_in(i), 1)) for i in range(solver.n_in())
                       if i not in self._slots}
        for i, arr in self._zeros.items():
            self._buf.set_arg(i, memoryview(arr))  # type: ignore[arg-type]
        self._results = [np.zeros(max(solver.nnz_out(i), 1)) for i in range(solver.n_out())]
        for i, arr in enumerate(self._results):
            self._buf.set_res(i, memoryview(arr))  # type: ignore[arg-type]
        self._out = self._results[list(solver.name_out()).index("x")]
        self._keep: list[Any] = []

    def solve(
        self, h: Any, q: Any, a_vals: Any, lba: Any, uba: Any, lbx: Any, ubx: Any,
    ) -> tuple[FloatArray, bool, str]:
        args = [np.ascontiguousarray(v, dtype=np.float64)
                for v in (h, q, a_vals[self._order], lba, uba, lbx, ubx)]
        for i, arr in zip(self._slots, args, strict=True):
            self._buf.set_arg(i, memoryview(arr))  # type: ignore[arg-type]
        self._keep = args  # the buffer holds raw pointers: keep the arrays alive
        self._eval()
        inner: dict[str, Any] = {}
        for mem in (1, 0):
            try:
                inner = self._solver.stats(mem)
                break
            except RuntimeError:
                continue
        x = self._out.copy()
        success = bool(inner.get("success", False))
        status = str(inner.get("return_status", "?"))
        return x, success, status


class IpoptReference:
    """Exact NLP: positions p_1..p_N per arm, ‖p_{k+1} − p_k‖ ≤ α·step, exact distances.

    Distances are constrained (squared) at every sample and at every interval's midpoint,
    arm–obstacle and arm–arm. Parameters: p0, goals, alpha, obstacle ends and velocities.
    All lengths are in the controller's scaled units.
    """

    def __init__(
        self, trocars: FloatArray, horizon: int, n_obs: int, r_tool: float, d_s: float,
        dt: float,
    ) -> None:
        ca = casadi()
        ops = casadi_ops()
        n_a, dim = trocars.shape
        self.n_a, self.dim, self.horizon, self.n_obs = n_a, dim, horizon, n_obs
        z = ca.SX.sym("z", horizon * n_a * dim)
        p0 = ca.SX.sym("p0", n_a * dim)
        goal = ca.SX.sym("g", n_a * dim)
        alpha = ca.SX.sym("alpha")
        obs = ca.SX.sym("obs", n_obs * (4 * dim + 1))  # a, b, va, vb, radius
        pos = [ca.reshape(p0, dim, n_a)] + [
            ca.reshape(z[k * n_a * dim:(k + 1) * n_a * dim], dim, n_a) for k in range(horizon)
        ]
        gm = ca.reshape(goal, dim, n_a)
        cost = 0
        g_list: list[Any] = []
        lbg: list[float] = []
        for k in range(1, horizon + 1):
            cost += ca.sumsqr(pos[k] - gm)
        for k in range(horizon):
            for a in range(n_a):
                g_list.append(ca.sumsqr(pos[k + 1][:, a] - pos[k][:, a]) - alpha**2)
                lbg.append(-ca.inf)

        def sqdist(p1: Any, q1: Any, p2: Any, q2: Any) -> Any:
            s, t = closest_params(p1, q1, p2, q2, ops)
            return ca.sumsqr(p1 + s * (q1 - p1) - p2 - t * (q2 - p2))

        tro = [ca.DM(trocars[a]) for a in range(n_a)]
        times = [float(k) for k in range(1, horizon + 1)] + [k + 0.5 for k in range(horizon)]
        for tk in times:
            lo = int(np.floor(tk))
            frac = tk - lo
            tips = pos[lo] if frac == 0 else (1 - frac) * pos[lo] + frac * pos[lo + 1]
            for a in range(n_a):
                for h in range(n_obs):
                    base = h * (4 * dim + 1)
                    ends = [obs[base + i * dim:base + (i + 1) * dim] for i in range(4)]
                    oa = ends[0] + tk * dt * ends[2]
                    ob = ends[1] + tk * dt * ends[3]
                    rr = r_tool + obs[base + 4 * dim] + d_s
                    g_list.append(sqdist(tro[a], tips[:, a], oa, ob) - rr**2)
                    lbg.append(0.0)
                for b in range(a + 1, n_a):
                    g_list.append(
                        sqdist(tro[a], tips[:, a], tro[b], tips[:, b]) - (2 * r_tool + d_s) ** 2
                    )
                    lbg.append(0.0)
        self._ubg = np.zeros(len(lbg))
        self._ubg[: horizon * n_a] = 0.0
        self._ubg[horizon * n_a:] = np.inf
        self._lbg = np.asarray(lbg, dtype=np.float64)
        nlp = {"x": z, "p": ca.vertcat(p0, goal, alpha, obs), "f": cost, "g": ca.vertcat(*g_list)}
        opts = {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": 1e-8, "ipopt.max_iter": 200, "error_on_fail": False,
        }
        self._solver = ca.nlpsol("mpc_ref", "ipopt", nlp, opts)

    def solve(
        self, z0: FloatArray, p0: FloatArray, goal: FloatArray, alpha: float, obs: FloatArray
    ) -> tuple[FloatArray, bool, str, int]:
        params = np.concatenate([p0.ravel(), goal.ravel(), [alpha], obs.ravel()])
        res = self._solver(x0=z0, p=params, lbg=self._lbg, ubg=self._ubg)
        stats = self._solver.stats()
        x = np.asarray(res["x"], dtype=np.float64).ravel()
        return x, bool(stats.get("success", False)), str(stats.get("return_status", "?")), int(
            stats.get("iter_count", 0)
        )
