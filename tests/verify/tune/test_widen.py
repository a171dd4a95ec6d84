"""Folded graphs against brute force: the statuses that a duration's folded graphs give for
every long timeout are those of ``taskvet check`` at each such timeout, and a family they
leave open is checked cell by cell (still exact)."""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction

from hypothesis import HealthCheck, given, settings

from automaton import Spec, UnsupportedSpecError, load, loads
from tests.paths import SPEC
from tests.specgen import specs
from tests.verify.tune.test_regions import boundary_points, brute_force, tunable_specs
from verify.check.abstraction import Abstraction, Config, Widening
from verify.check.checker import abstraction_of, check
from verify.tune.regions import tune_regions
from verify.tune.relations import relations, spec_at
from verify.tune.widen import Family, family_of


def _family(spec: Spec, param: str, box: dict[str, tuple[Fraction, Fraction]]
            ) -> Family | None:
    try:
        abstraction_of(spec)
        rel = relations(spec, box)
    except UnsupportedSpecError:
        return None
    return family_of(rel, param)


def _agree_for_long_timeouts(spec: Spec, family: Family, point: dict[str, Fraction]) -> bool:
    """Whether the folded statuses (when decided) are check's at several long timeouts, and
    the short ones are left to check; True when the family was decided."""
    p, period = family.param, spec.period
    k, decided = family.decided.get(family.key(point)) or (None, None)
    if k is None:
        family.verdicts(point)
        k, decided = family.decided[family.key(point)]
    for top in range(1, k + 3):  # the short timeouts are never folded
        assert family.verdicts({**point, p: (top - Fraction(1, 2)) * period}) is None
    if decided is None:
        return False
    for top in (k + 3, k + 4, k + 5, k + 8, k + 13):
        for value in ((top - 1) * period, (top - Fraction(1, 3)) * period):
            if family.top(value) != top:
                continue
            at = {**point, p: value}
            got = family.verdicts(at)
            assert got is not None
            for r in check(spec_at(spec, at)).results:
                if r.name != "parameter_constraints":
                    assert got[r.name] == r.status, f"{r.name} at {p}={value}: {got[r.name]}"
    return True


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=specs(abstractable=True, properties=True))
def test_folded_statuses_are_checks_at_every_long_timeout_of_random_specs(spec: Spec) -> None:
    family = _family(spec, "r", {"r": (Fraction(0), Fraction(10))})
    if family is None:
        return
    _agree_for_long_timeouts(spec, family, {"r": spec.parameters["r"].value})


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=tunable_specs())
def test_folded_statuses_are_checks_for_specs_tuned_over_three_parameters(spec: Spec) -> None:
    box = {"p": (Fraction("0.1"), Fraction("0.7")), "q": (Fraction("0.3"), Fraction("0.8")),
           "r": (Fraction("0"), Fraction("3"))}
    family = _family(spec, "r", box)
    if family is None:
        return
    for p, q in (("0.25", "0.6"), ("0.6", "0.3")):
        _agree_for_long_timeouts(spec, family, {"p": Fraction(p), "q": Fraction(q),
                                                "r": Fraction(0)})


_PARITY = """\
taskvet: 1
name: parity
period: 0.1
parameters: {r: 0.55}
inputs: {x: {type: real, min: 0, max: 1}}
timers: {tm: {while: "x > 0.5"}}
outputs: {mode: {type: enum, values: [m0, m1]}}
states:
  A: {initial: true, outputs: {mode: m0}}
  B: {outputs: {mode: m1}}
  T: {outputs: {mode: m0}}
on_invalid: A
transitions:
  - {from: A, to: T, when: "tm > r"}
  - {from: B, to: T, when: "tm > r"}
  - {from: A, to: B, when: "x > 0.5"}
  - {from: B, to: A, when: "true"}
  - {from: T, to: A, when: "x <= 0.5", reset: [tm]}
properties:
  - {name: times_out_from_a, invariant: "state == T and prev(state) != T -> prev(state) == A"}
"""


def test_a_verdict_that_alternates_with_the_timeout_is_left_open_and_checked_cell_by_cell(
) -> None:
    # Outside the band the state is A; each tick in it flips A and B, so the timeout comes
    # from A exactly when its count is odd.
    spec = loads(_PARITY, "parity.yaml")
    box = {"r": (Fraction(0), Fraction("1.5"))}
    family = _family(spec, "r", box)
    assert family is not None
    assert not _agree_for_long_timeouts(spec, family, {"r": Fraction(1)})  # open
    tuning = tune_regions(spec, box)
    assert tuning.widened == 0
    regions = tuning.result("times_out_from_a").regions
    assert {r.status for r in regions} == {"holds", "fails"} and len(regions) > 10
    brute_force(spec, tuning, list(boundary_points(tuning, [])))


def test_the_folded_graphs_over_and_under_approximate_the_long_timeouts_edge_by_edge(
) -> None:
    # The bundled spec folded at w = 1 (its top at 3) against two long timeouts: every edge of
    # theirs is an edge of 'over' and every edge of 'pumped' is one of theirs (configurations
    # mapped: counts from 1 to c - 1 to w, the top c to 3); 'under' is a part of theirs.
    spec = load(SPEC)
    folded = spec_at(spec, {"M_tol": Fraction("0.25")})
    graphs = {mode: abstraction_of(folded, widen=Widening(0, 1, mode))  # type: ignore[arg-type]
              for mode in ("over", "under", "pumped")}

    def labelled(a: Abstraction, image: Callable[[Config], Config]) -> set[tuple[object, ...]]:
        return {(image(a.configs[i]), e.cls, e.transition, e.outputs, image(a.configs[e.target]))
                for i, edges in enumerate(a.edges) for e in edges}

    def same(c: Config) -> Config:
        return c

    over, pumped = labelled(graphs["over"], same), labelled(graphs["pumped"], same)
    assert pumped <= over  # equal here: in the band nothing but the count changes
    for m in ("0.35", "0.6"):
        real = abstraction_of(spec_at(spec, {"M_tol": Fraction(m)}))
        top = max(c.counts[0] for c in real.configs)

        def image(c: Config, top: int = top) -> Config:
            band = 3 if c.counts[0] == top else min(c.counts[0], 1)
            return c._replace(counts=(band, *c.counts[1:]))

        theirs = labelled(real, image)
        assert theirs <= over and pumped <= theirs
        assert set(graphs["under"].configs) <= set(real.configs)
        assert all(c.counts[0] == 0 for c in graphs["under"].configs)


def test_the_bundled_spec_over_the_issues_timeouts_agrees_with_check_at_every_boundary(
) -> None:
    # T_l and T_h where they meet (the verdicts change there), M_tol over the issue's range:
    # the long timeouts come from the folded graphs; check is run cold on both sides of
    # every boundary, one double and one tick either side, and at long timeouts.
    spec = load(SPEC)
    box = {"T_l": (Fraction("0.29"), Fraction("0.31")), "T_h": (Fraction("0.3"),
                                                               Fraction("0.32")),
           "M_tol": (Fraction(0), Fraction(5))}
    tuning = tune_regions(spec, box)
    assert tuning.widened > 0 and tuning.folded > 0
    statuses = {r.status for res in tuning.results for r in res.regions}
    assert "fails" in statuses
    points = list(boundary_points(tuning, []))
    short = [pt for pt in points if pt["M_tol"] <= Fraction("0.4")]
    longer = [pt for pt in points if pt["M_tol"] > Fraction("0.4")]
    chosen = short[:: max(1, len(short) // 30)] + longer[:: max(1, len(longer) // 2)]
    for t_l, t_h in (("0.3", "0.3"), ("0.3", "0.31"), ("0.295", "0.3")):
        for m in ("0.1", "0.2", "0.3"):
            chosen.append({"T_l": Fraction(t_l), "T_h": Fraction(t_h), "M_tol": Fraction(m)})
    chosen.append({"T_l": Fraction("0.3"), "T_h": Fraction("0.3"), "M_tol": Fraction(5)})
    chosen.append({"T_l": Fraction("0.295"), "T_h": Fraction("0.3"), "M_tol": Fraction("1.3")})
    brute_force(spec, tuning, chosen)
