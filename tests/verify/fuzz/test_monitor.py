"""Runtime monitors against the model checker, on random specs and on mutants of the bundled one.

A property ``check`` proves is never violated by a monitor on a concrete run; a property it
refutes is violated by its own (shortest) counterexample on the last tick, and not before.
"""

from __future__ import annotations

import itertools
import math
import random
from fractions import Fraction
from typing import Any

import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from automaton import BadLine, Spec, compile, load, loads
from automaton.model import EnumDomain, RealDomain
from tests.paths import SPEC
from tests.specgen import batches, guards, samples_of, specs
from verify.check.checker import check
from verify.check.mutation import mutants
from verify.fuzz.monitor import monitor_trace, monitorable, monitors
from verify.logic.properties import parse_properties

OUTPUT_ATOMS = ["out > 0.5", "out <= 0", "mode == m0", "mode != m1", "out >= 0.1"]


@st.composite
def with_properties(draw: st.DrawFn) -> Spec:
    spec = draw(specs(abstractable=True))
    text = "\n".join(spec.source.lines)
    states = list(spec.state_names)
    timers = list(spec.timers)

    def atom() -> str:
        return draw(
            st.one_of(
                guards(timers, states, 1),
                st.sampled_from(OUTPUT_ATOMS + [f"prev(state) == {s}" for s in states]),
            )
        )

    lines = ["properties:"]
    for k in range(draw(st.integers(1, 3))):
        lines.append(f'  - {{name: inv{k}, invariant: "{atom()} -> {atom()}"}}')
    within = draw(st.integers(0, 3))
    lines.append(
        f'  - {{name: resp, response: {{if: "{atom()}", then: "{atom()}", '
        f"within: {within} ticks}}}}"
    )
    lines.append(f'  - {{name: prec, precedence: {{before: "{atom()}", then: "{atom()}"}}}}')
    lines.append(f'  - {{name: past, ltl: "G ({atom()} -> Y ({atom()}) or O ({atom()}))"}}')
    return loads(text + "\n" + "\n".join(lines) + "\n", "random.yaml")


def first_violations(spec: Spec, samples: list[Any]) -> dict[str, int]:
    return {v.property: v.tick for v in monitor_trace(spec, samples).violations}


@settings(max_examples=120, deadline=None, phases=[Phase.explicit, Phase.reuse, Phase.generate])
@given(st.data())
def test_monitors_agree_with_check_on_random_specs(data: st.DataObject) -> None:
    spec = data.draw(with_properties())
    report = check(spec)
    verdict = {r.name: r for r in report.results if r.kind != "builtin"}
    assert {m.name for m in monitors(spec)} == {"inv0", "resp", "prec", "past"} | {
        n for n in verdict if n.startswith("inv")
    }
    arrays = data.draw(batches(spec))
    for row in range(arrays["x"].shape[0]):
        seen = first_violations(spec, samples_of(spec, arrays, row))
        for name in seen:
            assert verdict[name].status == "fails", (name, row)
    for name, result in verdict.items():
        if result.status != "fails":
            continue
        cex = result.counterexample
        assert cex is not None
        seen = first_violations(spec, list(cex.samples))
        if result.kind == "ltl":  # a lasso: the violation lies somewhere on it
            assert name in seen, (name, cex.steps)
        else:  # the shortest counterexample: violated on its last tick, not before
            assert seen.get(name) == len(cex.samples) - 1, (name, seen, cex.steps)


def test_bundled_spec_holds_on_its_nominal_trace() -> None:
    spec = load(SPEC)
    from automaton import read_trace

    run = monitor_trace(spec, list(read_trace("specs/traces/nominal.jsonl")))
    assert run.violations == ()
    unmonitorable = sum(1 for p in spec.properties if "leads_to" in p or "reachable" in p)
    assert unmonitorable == 3
    assert len(run.monitored) == len(spec.properties) - unmonitorable
    assert run.ticks[-1].state == "End"


def test_mutants_of_the_bundled_spec_are_caught_on_their_counterexamples() -> None:
    spec = load(SPEC)
    checked = 0
    for mutant in itertools.islice(mutants(spec), 0, None, 7):
        report = check(mutant.spec)
        names = {p.name for p in parse_properties(mutant.spec) if monitorable(p)}
        for r in report.results:
            if r.name in names and r.status == "fails":
                assert r.counterexample is not None
                seen = first_violations(mutant.spec, list(r.counterexample.samples))
                if r.kind == "ltl":
                    assert r.name in seen, (mutant.name, r.name)
                else:
                    last = len(r.counterexample.samples) - 1
                    assert seen.get(r.name) == last, (mutant.name, r.name)
                checked += 1
        if checked >= 8:
            break
    assert checked >= 8


def test_response_reports_each_late_trigger() -> None:
    spec = load(SPEC)
    text = "\n".join(spec.source.lines).replace(
        "  - name: low_confidence_stops\n",
        "  - name: ui_within_three\n"
        "    response: {if: alpha <= T_l, then: state == UI, within: 3 ticks}\n"
        "  - name: low_confidence_stops\n",
    )
    spec = loads(text, "resp.yaml")
    (m,) = monitors(spec, ["ui_within_three"])
    sup = compile(spec)
    state = sup.initial()
    verdicts = []
    alphas = [0.05, 0.05, 0.9, 0.9, 0.9, 0.9, 0.9]
    for k, alpha in enumerate(alphas):
        sample = {"t": 0.1 * (k + 1), "action": "A01", "alpha": alpha}
        state, tick = sup.step(state, sample)
        verdicts.append(m.step(tick, sample))
    # triggers on ticks 0 and 1, never answered (ERR without ack): late on ticks 3 and 4
    assert verdicts == [True, True, True, False, False, True, True]
    assert m.violated_at == 3


def test_margin_measures_the_distance_to_the_threshold() -> None:
    spec = load(SPEC)
    (m,) = monitors(spec, ["autonomous_moves_need_confidence"])
    sup = compile(spec)
    t_h = float(spec.parameters["T_h"].value)
    state = sup.initial()
    first = {"t": 0.1, "action": "A04", "alpha": 0.99}
    state, tick = sup.step(state, first)
    assert m.step(tick, first)
    sample = {"t": 0.2, "action": "A04", "alpha": 0.95}  # the second tick of the hold moves
    state, tick = sup.step(state, sample)
    assert tick.state == "GTR"
    assert m.step(tick, sample)
    assert m.margin == pytest.approx(0.95 - t_h)
    m.reset()
    assert m.margin == math.inf


def test_invalid_samples_and_bad_lines_do_not_break_monitors() -> None:
    spec = load(SPEC)
    samples: list[Any] = [
        {"t": 0.05, "action": "A04", "alpha": 0.99},
        {"t": 0.1, "action": "A04", "alpha": 0.99},
        BadLine("not JSON"),
        {"t": 0.3, "action": "A09", "alpha": 0.99},
        {"t": 0.2, "action": "A04", "alpha": 0.99},
        {"t": 0.5, "action": "A04", "alpha": float("nan")},
    ]
    run = monitor_trace(spec, samples)
    assert [t.state for t in run.ticks] == ["I", "GTR", "ERR", "ERR", "ERR", "ERR"]
    assert run.violations == ()


def _random_samples(spec: Spec, rng: random.Random, length: int) -> list[Any]:
    """Samples near the spec's thresholds (its real parameters), a few of them invalid."""
    near = [float(p.value) for p in spec.parameters.values() if isinstance(p.value, Fraction)]
    near += [x + d for x in near for d in (-1e-9, 1e-9)]
    out: list[Any] = []
    for k in range(length):
        sample: dict[str, Any] = {"t": round(float(spec.period) * (k + 1), 9)}
        for name, inp in spec.inputs.items():
            d = inp.domain
            if isinstance(d, RealDomain):
                lo, hi = max(d.min, -10.0), min(d.max, 10.0)
                sample[name] = rng.choice(near) if rng.random() < 0.3 else rng.uniform(lo, hi)
            elif isinstance(d, EnumDomain):
                sample[name] = rng.choice(d.values)
            else:
                sample[name] = rng.random() < 0.5
        if rng.random() < 0.03:
            sample.pop(next(iter(spec.inputs)))  # invalid: a field missing
        out.append(sample)
    return out


@pytest.mark.parametrize("path", [SPEC, "specs/two_arms.yaml"])
def test_a_runs_lowest_margin_is_the_lowest_of_its_ticks_and_signed_by_the_verdicts(
    path: Any,
) -> None:
    spec = load(path)
    sup = compile(spec)
    rng = random.Random(7)
    traces = [_random_samples(spec, rng, 40) for _ in range(30)]
    for m in monitors(spec):
        for samples in traces:
            m.reset()
            state = sup.initial()
            margins, verdicts = [], []
            for sample in samples:
                state, tick = sup.step(state, sample)
                verdicts.append(m.step(tick, sample))
                margins.append(m.margin)
            assert m.lowest_margin(sup, samples) == min(margins)
            assert not any(math.isnan(x) for x in margins)
            if m.kind in ("invariant", "ltl"):  # a margin's sign is the tick's verdict
                signs = zip(margins, verdicts, strict=True)
                assert all(x >= 0 if ok else x <= 0 for x, ok in signs), m.name
