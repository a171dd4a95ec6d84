"""Risk and efficiency over the parameters: every risk of the spec on a grid of points, the
Pareto front of misread motion against task time and UI requests, and the recommended setting.

The grid is exact where the product is: a parameter compared with a real input (``alpha``)
takes the values where the error model's alpha classes have a cut pair (a cut at ``c`` and at
the double after it, the classes the spec's ``alpha <= c`` and ``alpha >= c`` need), inside
the box: there the product of :mod:`verify.risk` is exact, and between two such values the
model cannot tell the thresholds apart (refit it with finer classes to see more). A duration
compared with a timer takes the multiples of the period (one per cell of the timer's cut),
evenly thinned to ``per_axis`` values; a parameter read only by the constraints takes its box
ends. Points where the constraints fail are left out.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

from automaton import Spec
from automaton.analysis import Codegen
from verify.risk.analysis import risk_analysis
from verify.risk.errormodel import ErrorModel
from verify.risk.risks import Risk
from verify.tune.axes import decimal
from verify.tune.relations import relations, spec_at

__all__ = ["Setting", "TradeOff", "grid", "trade_off"]

Box = Mapping[str, tuple[Fraction, Fraction]]


@dataclass(frozen=True)
class Setting:
    """One point of the grid and every risk there (value, and whether its bound holds)."""

    point: Mapping[str, Fraction]
    values: Mapping[str, float]
    holds: Mapping[str, bool]

    @property
    def feasible(self) -> bool:
        return all(self.holds.values())

    def to_json(self) -> dict[str, Any]:
        return {
            "parameters": {p: decimal(v) for p, v in self.point.items()},
            "risks": {n: _finite(v) for n, v in self.values.items()},
            "holds": dict(self.holds),
        }


@dataclass(frozen=True)
class TradeOff:
    settings: tuple[Setting, ...]
    front: tuple[int, ...]  # indices of the Pareto-optimal settings
    objectives: Mapping[str, str]  # role -> risk name: misread, time, ui
    recommended: int | None  # index, or None when no setting meets every bound
    margins: Mapping[str, float]  # risk -> distance to its bound at the recommendation
    risks: tuple[Risk, ...]
    grid: Mapping[str, tuple[Fraction, ...]]
    seconds: float = field(compare=False)

    def to_json(self) -> dict[str, Any]:
        rec = None
        if self.recommended is not None:
            rec = {**self.settings[self.recommended].to_json(),
                   "margins": {n: _finite(v) for n, v in self.margins.items()}}
        return {
            "grid": {p: [decimal(v) for v in vs] for p, vs in self.grid.items()},
            "objectives": dict(self.objectives),
            "bounds": {r.name: f"{r.bound_op} {r.bound:g}" for r in self.risks},
            "settings": [s.to_json() for s in self.settings],
            "front": [self.settings[k].to_json() for k in self.front],
            "recommended": rec,
            "seconds": round(self.seconds, 6),
        }


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


def grid(spec: Spec, box: Box, model: ErrorModel, per_axis: int = 11
         ) -> dict[str, tuple[Fraction, ...]]:
    """The values of each parameter where the risks are computed (see the module docstring)."""
    rel = relations(spec, box)
    alpha_params = {p for name, ps in rel.real.items() for p in ps}
    timer_params = {p for _t, _op, p in rel.timers}
    cuts = model.alpha_cuts
    pairs = [c for c in cuts if math.nextafter(c, math.inf) in cuts]
    out: dict[str, tuple[Fraction, ...]] = {}
    for p, (lo, hi) in box.items():
        if p in alpha_params:
            values = sorted({Fraction(repr(c)) for c in pairs if lo <= Fraction(repr(c)) <= hi})
        elif p in timer_params:
            period = spec.period
            ks = range(math.ceil(lo / period), math.floor(hi / period) + 1)
            values = [k * period for k in _thin(list(ks), per_axis)]
        else:
            values = sorted({lo, hi})
        out[p] = tuple(values)
    return out


def _thin(items: list[int], n: int) -> list[int]:
    if len(items) <= n:
        return items
    step = (len(items) - 1) / (n - 1)
    return sorted({items[round(k * step)] for k in range(n)})


def _roles(risks: Sequence[Risk]) -> dict[str, str]:
    roles: dict[str, str] = {}
    for r in risks:
        if r.kind == "probability" and r.right == "misread" and r.operator == "F":
            roles.setdefault("misread", r.name)
        elif r.kind == "expected" and r.reward == "ticks":
            roles.setdefault("time", r.name)
        elif r.kind == "expected" and r.reward == "ui_entries":
            roles.setdefault("ui", r.name)
    return roles


def trade_off(spec: Spec, box: Box, model: ErrorModel, *, per_axis: int = 11,
              progress: Callable[[int, int], None] | None = None) -> TradeOff:
    """Every risk of ``spec`` at every grid point, the front and the recommendation."""
    t0 = time.perf_counter()
    values = grid(spec, box, model, per_axis)
    points = [dict(zip(values, combo, strict=True)) for combo in _product(list(values.values()))]
    points = [p for p in points if _constraints_hold(spec, p)]
    settings: list[Setting] = []
    risks: tuple[Risk, ...] = ()
    for k, point in enumerate(points):
        analysis = risk_analysis(spec_at(spec, point), model)
        risks = tuple(r.risk for r in analysis.risks if r.risk is not None)
        settings.append(Setting(point, {r.name: r.value for r in analysis.risks},
                                {r.name: r.holds for r in analysis.risks}))
        if progress is not None:
            progress(k + 1, len(points))
    roles = _roles(risks)
    keys = [roles[r] for r in ("misread", "time", "ui") if r in roles]
    front = _pareto([[s.values[k] for k in keys] for s in settings])
    recommended, margins = _recommend(settings, risks, roles.get("time"))
    return TradeOff(tuple(settings), tuple(front), roles, recommended, margins, risks, values,
                    time.perf_counter() - t0)


def _product(axes: list[tuple[Fraction, ...]]) -> list[tuple[Fraction, ...]]:
    out: list[tuple[Fraction, ...]] = [()]
    for axis in axes:
        out = [(*o, v) for o in out for v in axis]
    return out


def _constraints_hold(spec: Spec, point: Mapping[str, Fraction]) -> bool:
    gen = Codegen(spec_at(spec, point))
    return all(bool(gen.expr(e).const) for e, _text in spec.constraints)


_TOLERANCE = 1e-9  # the solver's values agree to about 1e-12; closer than this is a tie


def _pareto(rows: list[list[float]]) -> list[int]:
    """Indices of the rows no other row dominates (all objectives minimised; values within
    the tolerance of each other tie, and of tied rows the first stands for them)."""

    def close(x: float, y: float) -> bool:
        return abs(x - y) <= _TOLERANCE * max(1.0, abs(x), abs(y))

    def dominates(b: list[float], a: list[float]) -> bool:
        no_worse = all(x <= y or close(x, y) for x, y in zip(b, a, strict=True))
        better = any(x < y and not close(x, y) for x, y in zip(b, a, strict=True))
        return no_worse and better

    front: list[int] = []
    for i, a in enumerate(rows):
        if any(dominates(b, a) for j, b in enumerate(rows) if j != i):
            continue
        if any(all(close(x, y) for x, y in zip(rows[k], a, strict=True)) for k in front):
            continue
        front.append(i)
    return front


def _recommend(settings: Sequence[Setting], risks: Sequence[Risk], time_risk: str | None
               ) -> tuple[int | None, dict[str, float]]:
    """The feasible setting with the least expected task time (ties: the first), and each
    risk's margin to its bound there (positive: inside)."""
    feasible = [k for k, s in enumerate(settings) if s.feasible]
    if not feasible or time_risk is None:
        return None, {}
    best = min(feasible, key=lambda k: settings[k].values[time_risk])
    margins = {}
    for r in risks:
        v = settings[best].values[r.name]
        margins[r.name] = (r.bound - v) if r.bound_op in ("<=", "<") else (v - r.bound)
    return best, margins
