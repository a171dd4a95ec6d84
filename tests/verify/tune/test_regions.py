"""Tune's regions against brute force: ``taskvet check`` at random points and at every
boundary, exactly on it and one double (or one tick, or a rational nudge) either side."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from fractions import Fraction

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from automaton import Spec, UnsupportedSpecError, load, loads
from automaton.analysis import ordinal
from tests.paths import SPEC
from tests.specgen import specs
from verify.check.checker import abstraction_of, check
from verify.tune.axes import Edge, decimal
from verify.tune.regions import Tuning, tune_regions
from verify.tune.relations import relations, spec_at

Box = dict[str, tuple[Fraction, Fraction]]


def _around(v: Fraction, period: Fraction) -> Iterator[Fraction]:
    """``v``, the doubles next to its nearest double, one tick either side, and values a
    hair off it that round to the same double."""
    yield v
    d = float(v)
    for x in (math.nextafter(d, -math.inf), d, math.nextafter(d, math.inf)):
        yield Fraction(x)
    yield v - period
    yield v + period
    yield v + Fraction(1, 10**30)
    yield v - Fraction(1, 10**30)


def boundary_points(tuning: Tuning, extra: list[Mapping[str, Fraction]]
                    ) -> Iterator[dict[str, Fraction]]:
    """Every region's representative, and each parameter moved to each boundary near it."""
    box, period = tuning.box, tuning.spec.period
    for result in tuning.results:
        for region in result.regions:
            base = dict(region.point)
            yield base
            for p, (lo, hi) in region.box.items():
                for bound in (lo, hi):
                    edge = bound.edge
                    edge_value = bound.value if edge is None else edge.position(base)[0]
                    for v in _around(edge_value, period):
                        if box[p][0] <= v <= box[p][1]:
                            yield {**base, p: v}
    for point in extra:
        yield dict(point)


def brute_force(spec: Spec, tuning: Tuning, points: list[dict[str, Fraction]]) -> None:
    seen: dict[tuple[Fraction, ...], None] = {}
    for point in points:
        key = tuple(point[p] for p in tuning.box)
        if key in seen:
            continue
        seen[key] = None
        report = check(spec_at(spec, point))
        for r in report.results:
            got = tuning.result(r.name).status_at(point)
            where = ", ".join(f"{p}={decimal(v)}" for p, v in point.items())
            assert got == r.status, f"{r.name} at {where}: regions say {got}, check {r.status}"


def _tunable(spec: Spec, box: Box) -> Box | None:
    for names in (("p", "q", "r"), ("q", "r"), ("p", "q"), ("q",), ("r",), ("p",)):
        sub = {n: box[n] for n in names}
        try:
            relations(spec, sub)
        except UnsupportedSpecError:
            continue
        return sub
    return None


RANDOM_BOX: Box = {
    "p": (Fraction("0"), Fraction("0.6")),
    "q": (Fraction("0.25"), Fraction("0.9")),
    "r": (Fraction("0"), Fraction("1.2")),
}


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=specs(abstractable=True), data=st.data())
def test_random_specs_agree_with_check_at_every_boundary(spec: Spec, data: st.DataObject) -> None:
    try:
        abstraction_of(spec)
    except UnsupportedSpecError:
        return
    box = _tunable(spec, RANDOM_BOX)
    if box is None:
        return
    tuning = tune_regions(spec, box)
    fractions = st.fractions(min_value=0, max_value=1, max_denominator=1000)
    extra = []
    for _ in range(5):
        t = {p: data.draw(fractions) for p in box}
        extra.append({p: lo + (hi - lo) * t[p] for p, (lo, hi) in box.items()})
    brute_force(spec, tuning, list(boundary_points(tuning, extra)))


_ATOMS = ["x <= p", "x < q", "x >= q", "p < x < q", "x == p", "x > 0.5", "x != q", "e == u",
          "flag", "tm0 > r", "tm0 >= 0.3", "r <= tm0", "tm0 == 0.5", "p < q", "q <= 0.5"]


@st.composite
def tunable_specs(draw: st.DrawFn) -> Spec:
    """Random specs whose guards and properties compare p, q and r as tune supports them, so
    verdicts change inside the box."""
    n = draw(st.integers(2, 4))
    states = [f"S{k}" for k in range(n)]

    def guard(atoms_from: list[str] = _ATOMS) -> str:
        atoms = draw(st.lists(st.sampled_from(atoms_from), min_size=1, max_size=2))
        op = draw(st.sampled_from([" and ", " or "]))
        return op.join(f"({a})" for a in atoms)

    lines = [
        "taskvet: 1", "name: tunable",
        f"period: {draw(st.sampled_from(['0.1', '0.25']))}",
        "parameters: {p: 0.25, q: 0.6, r: 0.5}",
        "inputs:", "  x: {type: real, min: 0, max: 1}",
        "  e: {type: enum, values: [u, v]}", "  flag: {type: bool, default: false}",
        f'timers: {{tm0: {{while: "{guard([a for a in _ATOMS if "tm0" not in a])}"}}}}',
        "outputs: {mode: {type: enum, values: [m0, m1]}}", "states:",
    ]
    for k, name in enumerate(states):
        initial = "initial: true, " if k == 0 else ""
        lines.append(f"  {name}: {{{initial}outputs: {{mode: m{k % 2}}}}}")
    lines += [f"on_invalid: {states[0]}", "transitions:"]
    for _ in range(draw(st.integers(1, 6))):
        src, dst = draw(st.sampled_from(states)), draw(st.sampled_from(states))
        reset = ", reset: [tm0]" if draw(st.booleans()) else ""
        lines.append(f'  - {{from: {src}, to: {dst}, when: "{guard()}"{reset}}}')
    lines.append("properties:")
    for k in range(draw(st.integers(1, 4))):
        s = draw(st.sampled_from(states))
        kind = draw(st.sampled_from(["inv1", "inv2", "response", "reachable", "precedence"]))
        if kind == "inv1":
            body = f'invariant: "{guard()} -> state == {s}"'
        elif kind == "inv2":
            body = f'invariant: "state == {s} -> {guard()}"'
        elif kind == "response":
            body = f'response: {{if: "{guard()}", then: "state == {s}", within: 1 ticks}}'
        elif kind == "reachable":
            body = f'reachable: "state == {s} and {guard()}"'
        else:
            body = f'precedence: {{before: "{guard()}", then: "state == {s}"}}'
        lines.append(f"  - {{name: prop{k}, {body}}}")
    lines.append('constraints: ["p < q"]')
    return loads("\n".join(lines) + "\n", "tunable.yaml")


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=tunable_specs())
def test_specs_with_properties_agree_with_check_at_every_boundary(spec: Spec) -> None:
    box = {"p": (Fraction("0.1"), Fraction("0.7")), "q": (Fraction("0.3"), Fraction("0.8")),
           "r": (Fraction("0"), Fraction("0.5"))}
    tuning = tune_regions(spec, box)
    points = list(boundary_points(tuning, []))
    brute_force(spec, tuning, points[:: max(1, len(points) // 30)])


def test_the_bundled_spec_agrees_with_check_where_the_thresholds_meet() -> None:
    # A short M_tol keeps each cold check small; the thresholds are what this test moves.
    spec = spec_at(load(SPEC), {"M_tol": Fraction("0.3")})
    box: Box = {"T_l": (Fraction("0.25"), Fraction("0.35")),
                "T_h": (Fraction("0.3"), Fraction("0.4"))}
    tuning = tune_regions(spec, box)
    statuses = {r.status for res in tuning.results for r in res.regions}
    assert "fails" in statuses  # T_h at or below T_l breaks properties: there is something to find
    near = {tuple(p.values()): p for p in boundary_points(tuning, [])
            if abs(p["T_h"] - p["T_l"]) < Fraction(1, 10**6)}
    points = [near[k] for k in sorted(near)]
    assert len(points) > 10
    brute_force(spec, tuning, points[:: max(1, len(points) // 25)])


def test_each_result_partitions_the_box_and_a_result_that_ignores_a_parameter_spans_it() -> None:
    spec = load(SPEC)
    box: Box = {"T_h": (Fraction("0.3"), Fraction("0.99")),
                "M_tol": (Fraction("0"), Fraction("0.2"))}
    tuning = tune_regions(spec, box)
    grid = [{"T_h": Fraction(k, 40), "M_tol": Fraction(m, 100)}
            for k in range(12, 40) for m in range(0, 21)]
    for result in tuning.results:
        for point in grid:
            result.status_at(point)  # exactly one region contains it
    # The constraints read M_tol (M_tol > 0) but not T_h in this box (T_l is below it).
    constraints = tuning.result("parameter_constraints")
    assert {r.status for r in constraints.regions} == {"holds", "fails"}
    for region in constraints.regions:
        lo, hi = region.box["T_h"]
        assert (lo.edge, hi.edge, lo.value, hi.value) == (None, None, box["T_h"][0], box["T_h"][1])
    fails = [r for r in constraints.regions if r.status == "fails"]
    assert [r.to_json()["box"]["M_tol"] for r in fails] == [
        {"lo": "0", "hi": "0", "lo_closed": True, "hi_closed": True}
    ]


def test_a_failing_region_has_a_counterexample_that_replays_at_its_point() -> None:
    spec = load(SPEC)
    box: Box = {"T_l": (Fraction("0.3"), Fraction("0.5")), "T_h": (Fraction("0.3"),
                                                                  Fraction("0.6"))}
    tuning = tune_regions(spec, box)
    found = 0
    for result in tuning.results:
        for region in result.regions:
            cex = region.counterexample
            if cex is None:
                continue
            found += 1
            assert region.status != "holds"
            at = check(spec_at(spec, region.point)).results
            same = next(r for r in at if r.name == result.name)
            assert same.status == region.status and same.counterexample is not None
            assert [s["state"] for s in cex["steps"]] == [
                s["state"] for s in same.counterexample.steps
            ]
            assert cex["parameters"] == {p: decimal(v) for p, v in region.point.items()}
    assert found


@given(st.fractions(min_value=-3, max_value=3, max_denominator=10**20),
       st.sampled_from(["0.1", "0.3", "0.5", "-0.25", "1e-300"]), st.integers(-3, 3))
def test_a_double_edge_splits_exactly_where_the_nearest_double_changes(
    v: Fraction, ref: str, k: int
) -> None:
    edge = Edge(ref, k)
    m, below = edge.position({})
    assert edge.is_above(v, {}) == (ordinal(float(v)) >= ordinal(float(Fraction(ref))) + k)
    assert edge.is_above(m, {}) == (not below)
    assert edge.is_above(v, {}) == (v > m or (v == m and not below))


@pytest.mark.parametrize("v", ["0", "0.125", "-2.5", "1e-30", "123.456"])
def test_decimals_are_exact(v: str) -> None:
    assert Fraction(decimal(Fraction(v))) == Fraction(v)


@settings(max_examples=30, deadline=None)
@given(spec=specs(abstractable=True), data=st.data())
def test_the_cut_model_is_the_abstraction_partition(spec: Spec, data: st.DataObject) -> None:
    box = _tunable(spec, RANDOM_BOX)
    if box is None:
        return
    rel = relations(spec, box)
    point = {p: data.draw(st.sampled_from([lo, hi, (lo + hi) / 2, Fraction("0.5")]))
             for p, (lo, hi) in box.items()}
    try:
        a = abstraction_of(spec_at(spec, point))
    except UnsupportedSpecError:
        return
    for part in a.inputs:
        if part.name in rel.real:
            assert rel.cuts_at(part.name, point) == part.cuts


def test_the_default_box_comes_from_the_constraints_and_names_what_they_leave_open() -> None:
    from verify.tune.box import default_box

    spec = loads(
        "taskvet: 1\nname: b\nperiod: 0.1\nparameters: {a: 0.2, b: 0.5, c: 1}\n"
        "constraints: ['0 < a < b < 1', 'a >= 1 / 8', 'c > 0']\n"
        "inputs: {x: {type: real, min: 0, max: 1}}\nstates: {S: {initial: true}}\n"
        "on_invalid: S\ntransitions: []\n",
        "b.yaml",
    )
    box, notes = default_box(spec)
    assert box == {"a": (Fraction(1, 8), Fraction(1)), "b": (Fraction(1, 8), Fraction(1))}
    assert len(notes) == 1 and "c keeps its value 1" in notes[0] and "--param c=LO:HI" in notes[0]


def test_a_parameter_in_arithmetic_is_refused_naming_the_comparison() -> None:
    spec = loads(
        "taskvet: 1\nname: b\nperiod: 0.1\nparameters: {p: 0.2}\n"
        "inputs: {x: {type: real, min: 0, max: 1}}\nstates: {S: {initial: true}, T: {}}\n"
        "on_invalid: S\ntransitions: [{from: S, to: T, when: 'x / 4 + p > 0.3'}]\n",
        "b.yaml",
    )
    with pytest.raises(UnsupportedSpecError, match=r"x / 4 \+ p > 0.3"):
        relations(spec, {"p": (Fraction(0), Fraction(1))})
