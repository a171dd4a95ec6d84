"""Exact probabilities and expected rewards on a product chain.

Unbounded questions: a graph precomputation finds the states with probability 0 (no path to
the event) and 1 (no path that avoids it forever or ends the task first), then one sparse
linear solve (scipy's SuperLU) gives the rest. Bounded ones (``within``) iterate the chain
that many ticks. Expected rewards accumulate until a target transition; a state that misses
the target with positive probability has an infinite expectation, reported as such.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from automaton.errors import TaskvetError

__all__ = ["SolverError", "Transitions", "expected_reward", "until_probability"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


class SolverError(TaskvetError, ArithmeticError):
    """The linear system could not be solved to the stated accuracy."""


@dataclass(frozen=True)
class Transitions:
    """A chain's transitions as parallel arrays (one entry per transition)."""

    n: int
    source: npt.NDArray[np.int64]
    target: npt.NDArray[np.int64]
    probability: FloatArray

    def matrix(self, mask: BoolArray | None = None) -> sp.csr_matrix:
        keep = slice(None) if mask is None else mask
        return sp.csr_matrix(
            (self.probability[keep], (self.source[keep], self.target[keep])),
            shape=(self.n, self.n),
        )


def until_probability(
    chain: Transitions,
    *,
    stay: BoolArray,
    goal: BoolArray,
    start: int = 0,
    within: int | None = None,
) -> float:
    """The probability, from ``start``, that a transition in ``goal`` is taken, every earlier
    one being in ``stay`` (``F q``: ``stay`` everything; ``p U q``: the transitions where p
    holds). With ``within``, the goal transition must be among the first ``within`` ticks."""
    go = chain.matrix(goal)
    on = chain.matrix(stay & ~goal)
    b = np.asarray(go.sum(axis=1)).ravel()
    if within is not None:
        x = np.zeros(chain.n)
        for _ in range(within):
            x = b + on @ x
        return float(x[start])
    maybe = _can_reach(on, b > 0)
    # probability 1: no path along ``on`` to a state that can fail (a transition that is
    # neither the goal nor allowed, or a step into a state with probability 0)
    fails = np.zeros(chain.n, dtype=bool)
    bad = ~goal & (~stay | ~maybe[chain.target]) & (chain.probability > 0)
    fails[chain.source[bad]] = True
    one = maybe & ~_can_reach(on, fails | ~maybe)
    x = np.zeros(chain.n)
    x[one] = 1.0
    idx = np.nonzero(maybe & ~one)[0]
    if idx.size:
        sub = on[idx][:, idx]
        rhs = b[idx] + np.asarray(on[idx][:, np.nonzero(one)[0]].sum(axis=1)).ravel()
        system = sp.identity(idx.size, format="csc") - sub.tocsc()
        x[idx] = _solve(system, rhs)
    return float(min(1.0, max(0.0, x[start])))


def expected_reward(
    chain: Transitions,
    *,
    reward: FloatArray,
    target: BoolArray,
    start: int = 0,
) -> float:
    """The expected sum of ``reward`` (one value per transition) over the transitions before
    the first one in ``target`` (PRISM's ``R=? [F target]`` on the chain whose states are the
    transitions' targets); ``inf`` where the target is missed with positive probability."""
    into = chain.matrix(target)
    on = chain.matrix(~target)
    kept = np.where(target, 0.0, reward)
    # per source, the probability-weighted reward of its transitions (summed per transition:
    # two transitions between the same states may carry different rewards)
    b = np.bincount(chain.source, weights=chain.probability * kept,
                    minlength=chain.n).astype(np.float64)
    enters = np.asarray(into.sum(axis=1)).ravel() > 0
    never = ~_can_reach(on, enters)
    certain = ~_can_reach(on, never)  # no path (before the target) to a state that misses it
    if not certain[start]:
        return float("inf")
    # no reward before the target is reachable: exactly 0
    earns = _can_reach(on, b > 0)
    if not earns[start]:
        return 0.0
    idx = np.nonzero(certain & earns)[0]
    sub = on[idx][:, idx]
    system = sp.identity(idx.size, format="csc") - sub.tocsc()
    x = _solve(system, b[idx])
    if float(x.min(initial=0.0)) < -1e-9 * max(1.0, float(np.abs(x).max(initial=0.0))):
        raise SolverError(
            "the expected reward is too large to compute reliably (the target is reached "
            f"only along paths of vanishing probability; the solve gave {float(x.min()):.3g})"
        )
    position = int(np.searchsorted(idx, start))
    return float(x[position])


def _can_reach(on: sp.csr_matrix, sources: BoolArray) -> BoolArray:
    """States with a path along ``on`` to a state where ``sources`` holds (itself included)."""
    reverse = on.T.tocsr()
    seen = sources.copy()
    frontier = np.nonzero(sources)[0]
    while frontier.size:
        nxt = np.unique(reverse[frontier].indices)
        nxt = nxt[~seen[nxt]]
        seen[nxt] = True
        frontier = nxt
    return seen


def _solve(system: sp.csc_matrix, rhs: FloatArray) -> FloatArray:
    x = spla.spsolve(system, rhs)
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    residual = float(np.abs(system @ x - rhs).max()) if rhs.size else 0.0
    norm = float(abs(system).sum(axis=1).max()) if rhs.size else 0.0
    scale = norm * float(np.abs(x).max(initial=0.0)) + float(np.abs(rhs).max(initial=0.0))
    if not np.all(np.isfinite(x)) or residual > 1e-12 * max(scale, 1.0):
        raise SolverError(
            f"the linear solve did not converge (residual {residual:.3g}); the chain may be "
            "too ill-conditioned for a direct solve"
        )
    return x
