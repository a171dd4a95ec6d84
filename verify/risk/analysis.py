"""Every risk of a spec, computed exactly on the product chain, with statistical checks::

    from automaton import load
    from verify.risk import load_error_model, risk_analysis

    result = risk_analysis(load(SPEC), load_error_model(ERROR_MODEL), smc_runs=10_000)
    for r in result.risks:
        print(r.name, r.value, r.holds, r.smc)
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from automaton import Spec
from verify.risk.errormodel import ErrorModel
from verify.risk.product import Product, build_product
from verify.risk.risks import REWARDS, Risk, parse_risks
from verify.risk.solve import expected_reward, until_probability

__all__ = [
    "Estimate",
    "RiskAnalysis",
    "RiskResult",
    "most_likely_runs",
    "risk_analysis",
    "simulate",
]


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A statistical estimate: ``runs`` simulated tasks, the estimate and its 95 % interval
    (Clopper–Pearson for probabilities, normal for expectations)."""

    runs: int
    estimate: float
    interval: tuple[float, float]

    def to_json(self) -> dict[str, Any]:
        return {"runs": self.runs, "estimate": self.estimate, "interval": list(self.interval)}


@dataclasses.dataclass(frozen=True)
class RiskResult:
    name: str
    kind: str
    value: float
    bound: str
    holds: bool
    smc: Estimate | None = None
    risk: Risk | None = None
    seconds: float = 0.0
    """Wall seconds of its exact value and its simulation (not in :meth:`to_json`, whose
    bytes a seed fixes)."""

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "value": self.value if math.isfinite(self.value) else None,
            "bound": self.bound,
            "holds": self.holds,
            "smc": None if self.smc is None else self.smc.to_json(),
        }


@dataclasses.dataclass(frozen=True)
class RiskAnalysis:
    product: Product
    risks: tuple[RiskResult, ...]
    seconds: float

    @property
    def ok(self) -> bool:
        return all(r.holds for r in self.risks)


def risk_analysis(
    spec: Spec, model: ErrorModel, *, smc_runs: int = 0, seed: int = 0
) -> RiskAnalysis:
    """Build the product of ``spec`` with ``model`` and compute every risk of the spec."""
    started = time.perf_counter()
    risks = parse_risks(spec, model.actions)
    texts = list(dict.fromkeys(t for r in risks for t in r.atoms))
    atoms = [next(r.atoms[t] for r in risks if t in r.atoms) for t in texts]
    product = build_product(spec, model, atoms, texts)
    index = {t: k for k, t in enumerate(texts)}
    results = []
    for risk in risks:
        t0 = time.perf_counter()
        value = exact_value(product, risk, index)
        estimate = simulate(product, risk, index, runs=smc_runs, seed=seed) if smc_runs else None
        bound = f"{risk.bound_op} {risk.bound:g}"
        seconds = time.perf_counter() - t0
        results.append(
            RiskResult(
                risk.name, risk.kind, value, bound, risk.holds(value), estimate, risk, seconds
            )
        )
    return RiskAnalysis(product, tuple(results), time.perf_counter() - started)


def _masks(product: Product, risk: Risk, index: dict[str, int]) -> tuple[Any, Any]:
    """(stay, goal) transition masks of a probability risk."""
    n = product.n_transitions
    every = np.ones(n, dtype=bool)
    right = product.holds(index[risk.right])
    if risk.operator == "F":
        return every, right
    if risk.operator == "G":  # P(G A) = 1 - P(F not A), the complement taken by the caller
        return every, ~right
    assert risk.left is not None
    return product.holds(index[risk.left]), right


def _not_done(product: Product) -> npt.NDArray[np.bool_]:
    live: npt.NDArray[np.bool_] = product.chain.source != product.done
    return live


def exact_value(product: Product, risk: Risk, index: dict[str, int]) -> float:
    chain = product.chain
    if risk.kind == "probability":
        stay, goal = _masks(product, risk, index)
        goal = goal & _not_done(product)
        p = until_probability(chain, stay=stay, goal=goal, within=risk.within)
        return 1.0 - p if risk.operator == "G" else p
    assert risk.reward is not None
    reward = product.holds(index[REWARDS[risk.reward]]).astype(np.float64)
    reward[~_not_done(product)] = 0.0
    target = product.holds(index[risk.right]) | (chain.target == product.done)
    return expected_reward(chain, reward=reward, target=target & _not_done(product))


# ------------------------------------------------------------------------------ simulation


def simulate(
    product: Product, risk: Risk, index: dict[str, int], *, runs: int, seed: int
) -> Estimate:
    """``runs`` tasks drawn from the product chain (vectorised), for one risk."""
    chain = product.chain
    order = np.argsort(chain.source, kind="stable")
    src, dst, prob = chain.source[order], chain.target[order], chain.probability[order]
    bits = product.bits[order]
    start = np.searchsorted(src, np.arange(chain.n))
    cum = np.cumsum(prob)
    base = np.concatenate([[0.0], cum])[start]
    rng = np.random.default_rng(seed)
    state = np.zeros(runs, dtype=np.int64)
    alive = np.ones(runs, dtype=bool)
    hit = np.zeros(runs, dtype=bool)
    total = np.zeros(runs)
    limit = risk.within if risk.within is not None else 1_000_000
    for _tick in range(limit):
        if not alive.any():
            break
        live = np.nonzero(alive)[0]
        u = rng.random(live.size)
        s = state[live]
        mass = _row_mass(cum, base, start, s, src.size)
        pick = np.searchsorted(cum, base[s] + u * mass, side="right")
        pick = np.minimum(pick, src.size - 1)
        b = bits[pick]
        state[live] = dst[pick]
        _advance(risk, index, b, live, alive, hit, total, dst[pick] == product.done)
    if risk.kind == "probability":
        successes = int(hit.sum())
        p = successes / runs
        lo, hi = clopper_pearson(successes, runs)
        if risk.operator == "G":
            p, lo, hi = 1 - p, 1 - hi, 1 - lo
        return Estimate(runs, p, (lo, hi))
    mean = float(total.mean())
    half = 1.96 * float(total.std(ddof=1)) / math.sqrt(runs) if runs > 1 else float("inf")
    return Estimate(runs, mean, (mean - half, mean + half))


def _row_mass(cum: Any, base: Any, start: Any, s: Any, size: int) -> Any:
    end = np.append(start[1:], size)
    top = np.concatenate([[0.0], cum])[end[s]]
    return top - base[s]


def _advance(
    risk: Risk, index: dict[str, int], b: Any, live: Any, alive: Any, hit: Any, total: Any,
    ended: Any,
) -> None:
    if risk.kind == "probability":
        right = (b >> index[risk.right]) & 1 == 1
        if risk.operator == "G":
            right = ~right
        stay = np.ones_like(right) if risk.left is None else (b >> index[risk.left]) & 1 == 1
        hit[live[right]] = True
        stop = right | ~stay | ended
    else:
        assert risk.reward is not None
        stop = ((b >> index[risk.right]) & 1 == 1) | ended
        total[live] += ((b >> index[REWARDS[risk.reward]]) & 1) * ~stop
    alive[live[stop]] = False


def clopper_pearson(successes: int, runs: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper–Pearson) interval of a binomial proportion."""
    from scipy.stats import beta

    tail = (1 - level) / 2
    lo = 0.0 if successes == 0 else float(beta.ppf(tail, successes, runs - successes + 1))
    hi = 1.0 if successes == runs else float(beta.ppf(1 - tail, successes + 1, runs - successes))
    return lo, hi


def rewards_of(results: Sequence[RiskResult]) -> list[str]:
    return [r.name for r in results if r.kind == "expected"]


def most_likely_path(product: Product, risk: Risk, index: dict[str, int]) -> list[int] | None:
    """The transitions of the most probable run to the risk's event (for ``G``: to its
    violation), as transition indices; None when there is none."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra

    chain = product.chain
    if risk.kind != "probability":
        return None
    stay, goal = _masks(product, risk, index)
    goal = goal & _not_done(product)
    if not goal.any():
        return None
    on = stay & ~goal & (chain.probability > 0)
    weight = -np.log(np.maximum(chain.probability, 1e-300)) + 1e-12
    graph = sp.csr_matrix((weight[on], (chain.source[on], chain.target[on])), shape=(chain.n,) * 2)
    dist, pred = dijkstra(graph, indices=0, return_predecessors=True)
    ends = np.nonzero(goal)[0]
    total = dist[chain.source[ends]] + weight[ends]
    best = int(ends[int(np.argmin(total))])
    if not np.isfinite(total.min()):
        return None
    path = [best]
    node = int(chain.source[best])
    while node != 0:
        parent = int(pred[node])
        candidates = np.nonzero(on & (chain.source == parent) & (chain.target == node))[0]
        path.append(int(candidates[np.argmin(weight[candidates])]))
        node = parent
    return path[::-1]


def most_likely_runs(analysis: RiskAnalysis, period: float) -> dict[str, list[dict[str, Any]]]:
    """Per exceeded probability risk of ``analysis``, the samples of the most likely run to its
    event (:func:`most_likely_path`, as :func:`path_samples`)."""
    index = {t: k for k, t in enumerate(analysis.product.atoms)}
    runs: dict[str, list[dict[str, Any]]] = {}
    for r in analysis.risks:
        if r.holds or r.risk is None:
            continue
        path = most_likely_path(analysis.product, r.risk, index)
        if path is not None:
            runs[r.name] = path_samples(analysis.product, path, period)
    return runs


def path_samples(product: Product, path: list[int], period: float) -> list[dict[str, Any]]:
    """The samples of a product path, for ``taskvet run`` (the true action as ``_truth``)."""
    out = []
    for k, transition in enumerate(path):
        sample = product.abstraction.sample(int(product.classes[transition]), period * (k + 1))
        truth = sample.pop("truth", None)
        sample["_truth"] = truth
        out.append(sample)
    return out
