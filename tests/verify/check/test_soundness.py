"""Verdicts against concrete runs, on random specs and random properties.

A property the checker proves is never violated by any concrete run we try; a property it
refutes is violated, concretely, by its own counterexample.
"""

from __future__ import annotations

from typing import Any

from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from automaton import Spec, compile, loads
from automaton import expr as ex
from tests.specgen import batches, guards, samples_of, specs
from verify.check.checker import check
from verify.logic.propcode import PropertyCodegen
from verify.logic.properties import parse_properties

OUTPUT_ATOMS = ["out > 0.5", "out <= 0", "mode == m0", "mode != m1", "out >= 0.1"]


@st.composite
def with_invariants(draw: st.DrawFn) -> Spec:
    spec = draw(specs(abstractable=True))
    text = "\n".join(spec.source.lines)
    states = list(spec.state_names)
    timers = list(spec.timers)
    lines = ["properties:"]
    for k in range(draw(st.integers(1, 4))):
        lhs = draw(
            st.one_of(
                guards(timers, states, 1), st.sampled_from([f"prev(state) == {s}" for s in states])
            )
        )
        rhs = draw(st.one_of(guards(timers, states, 1), st.sampled_from(OUTPUT_ATOMS)))
        lines.append(f'  - {{name: p{k}, invariant: "{lhs} -> {rhs}"}}')
    lines.append(f'  - {{name: r0, reachable: "state == {draw(st.sampled_from(states))}"}}')
    return loads(text + "\n" + "\n".join(lines) + "\n", "random.yaml")


def concrete_values(spec: Spec, samples: list[Any]) -> list[dict[str, bool]]:
    """Each property's value on each tick of a concrete run (None on skipped ticks)."""
    sup = compile(spec)
    gen = PropertyCodegen(spec)
    props = parse_properties(spec)
    fns = {p.name: gen.property_function(p.parts[""]) for p in props}
    state = sup.initial()
    out = []
    for sample in samples:
        new, tick = sup.step(state, sample)
        row = {}
        for p in props:
            reads_inputs = bool(ex.names(p.parts[""]) & set(spec.inputs))
            if tick.invalid is not None and reads_inputs:
                continue  # inputs unknown on an invalid tick
            inputs = {} if tick.invalid is not None else sup.validate(sample, state.last_t)[0]
            row[p.name] = fns[p.name](
                inputs, new.state, new.outputs, new.counts, state.state, state.outputs, state.counts
            )
        out.append(row)
        state = new
    return out


@settings(max_examples=150, phases=[Phase.explicit, Phase.reuse, Phase.generate])
@given(st.data())
def test_verdicts_match_concrete_runs(data: st.DataObject) -> None:
    spec = data.draw(with_invariants())
    report = check(spec)
    arrays = data.draw(batches(spec))
    verdict = {r.name: r for r in report.results}
    for row in range(arrays["x"].shape[0]):
        values = concrete_values(spec, samples_of(spec, arrays, row))
        for name, result in verdict.items():
            if result.kind == "invariant" and result.status == "holds":
                assert all(v.get(name, True) for v in values), (name, row)
    for name, result in verdict.items():
        cex = result.counterexample
        if result.kind == "invariant" and result.status == "fails":
            assert cex is not None
            values = concrete_values(spec, list(cex.samples))
            assert values[-1].get(name) is False, name
            assert all(v.get(name, True) for v in values[:-1]), name  # shortest: first violation
        if result.kind == "reachable" and result.status == "holds":
            assert cex is not None
            assert concrete_values(spec, list(cex.samples))[-1].get(name) is True
