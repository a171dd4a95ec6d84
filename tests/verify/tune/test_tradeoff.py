"""The trade-off: exact risks on the grid the error model resolves, the front, the
recommendation."""

from __future__ import annotations

import math
from fractions import Fraction

from automaton import load
from tests.paths import ROOT, SPEC
from verify.risk import load_error_model, risk_analysis
from verify.tune.refit import with_pairs
from verify.tune.relations import spec_at
from verify.tune.tradeoff import grid, trade_off

MODEL = ROOT / "models" / "tifc_error_model.json"


def test_the_grid_is_where_the_model_has_cut_pairs() -> None:
    spec, model = load(SPEC), load_error_model(MODEL)
    pairs = [c for c in model.alpha_cuts if math.nextafter(c, math.inf) in model.alpha_cuts]
    box = {"T_h": (Fraction("0.3"), Fraction("0.99")), "M_tol": (Fraction("1"), Fraction("2"))}
    values = grid(spec, box, model, per_axis=3)
    assert values["T_h"] == tuple(Fraction(repr(c)) for c in pairs if 0.3 <= c <= 0.99)
    assert values["M_tol"] == (Fraction(1), Fraction("1.5"), Fraction(2))
    assert with_pairs((0.5,), [0.7]) == (0.5, 0.7, math.nextafter(0.7, 1.0))


def test_settings_are_the_risks_there_and_the_front_is_not_dominated() -> None:
    spec, model = load(SPEC), load_error_model(MODEL)
    box = {"M_tol": (Fraction("0.1"), Fraction("0.3"))}
    trade = trade_off(spec, box, model, per_axis=3)
    assert [s.point["M_tol"] for s in trade.settings] == [Fraction(k, 10) for k in (1, 2, 3)]
    for s in trade.settings:
        direct = risk_analysis(spec_at(spec, s.point), model)
        assert {r.name: r.value for r in direct.risks} == dict(s.values)
        assert {r.name: r.holds for r in direct.risks} == dict(s.holds)
    keys = [trade.objectives[k] for k in ("misread", "time", "ui")]
    rows = [[s.values[k] for k in keys] for s in trade.settings]
    for k in trade.front:
        assert not any(all(x < y for x, y in zip(b, rows[k], strict=True)) for b in rows)
    feasible = [k for k, s in enumerate(trade.settings) if s.feasible]
    if feasible:
        assert trade.recommended in feasible
        assert all(m >= 0 for m in trade.margins.values())
    else:
        assert trade.recommended is None and trade.to_json()["recommended"] is None
