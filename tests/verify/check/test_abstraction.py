"""The abstraction is the executable's semantics: every edge is what step does."""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from automaton import Spec, SupervisorState, compile, load
from tests.paths import SPEC
from tests.specgen import specs
from verify.check.abstraction import INVALID, Abstraction, _Builder, build
from verify.check.evaluator import Evaluator
from verify.logic.properties import parse_properties


def saturate(a: Abstraction, counts: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(min(c, t.saturation) for c, t in zip(counts, a.timers, strict=True))


def check_edges_against_step(a: Abstraction) -> int:
    sup = a.sup
    period = float(sup.spec.period)
    checked = 0
    for i, cfg in enumerate(a.configs):
        outputs = tuple(v if v is not None else 0.0 for v in cfg.memory)
        state = SupervisorState(5, cfg.state, cfg.counts, outputs, 0.0)  # type: ignore[arg-type]
        for edge in a.edges[i]:
            new, tick = sup.step(state, a.sample(edge.cls, period))
            target = a.configs[edge.target]
            assert new.state == target.state, (i, edge)
            assert saturate(a, new.counts) == target.counts, (i, edge)
            assert tick.output_values == edge.outputs, (i, edge)
            expected = None if edge.transition < 0 else sup.spec.transitions[edge.transition].name
            assert tick.transition == expected
            assert (tick.invalid is not None) == (edge.cls == INVALID)
            checked += 1
    return checked


def check_paths_replay(a: Abstraction) -> None:
    """Each configuration is reached, concretely, by replaying its breadth-first path."""
    sup = a.sup
    period = sup.spec.period
    for j, cfg in enumerate(a.configs):
        path = a.path_to(j)
        samples = [a.sample(e.cls, float(period * (k + 1))) for k, (_, e) in enumerate(path)]
        state = sup.initial()
        for sample in samples:
            state, _ = sup.step(state, sample)
        assert state.state == cfg.state
        assert saturate(a, state.counts) == cfg.counts
        memory = tuple(
            v if m is not None else None for v, m in zip(state.outputs, cfg.memory, strict=True)
        )
        assert memory == cfg.memory


def test_bundled_spec_abstraction_is_exact() -> None:
    a = build(compile(load(SPEC)))
    assert check_edges_against_step(a) == a.n_edges > 0
    check_paths_replay(a)
    # alpha == T_l and alpha == T_h are regions of their own, with the boundary as value.
    alpha = next(p for p in a.inputs if p.name == "alpha")
    spec = load(SPEC)
    t_l, t_h = (float(spec.parameters[n].value) for n in ("T_l", "T_h"))
    assert t_l in alpha.representatives and t_h in alpha.representatives


@settings(max_examples=150)
@given(specs(abstractable=True))
def test_random_spec_abstractions_are_exact(spec: object) -> None:
    a = build(compile(spec))  # type: ignore[arg-type]
    check_edges_against_step(a)
    check_paths_replay(a)


@settings(max_examples=30)
@given(st.data())
def test_abstraction_over_approximates_no_concrete_run(data: st.DataObject) -> None:
    """Every configuration a random concrete run visits is in the abstraction."""
    from tests.specgen import batches, samples_of

    spec = data.draw(specs(abstractable=True))
    a = build(compile(spec))
    known = set(a.configs)
    arrays = data.draw(batches(spec))
    sup = a.sup
    for row in range(arrays["x"].shape[0]):
        state = sup.initial()
        for sample in samples_of(spec, arrays, row):
            state, _ = sup.step(state, sample)
            memory = tuple(
                v if m is not None else None
                for v, m in zip(state.outputs, a.configs[0].memory, strict=True)
            )
            cfg = (state.state, saturate(a, state.counts), memory)
            assert cfg in known


def _searched(spec: Spec, properties: list[Any], by_level: bool) -> tuple[Abstraction, Any]:
    builder = _Builder(compile(spec), properties, None)
    builder.by_level = by_level
    return builder.explore(), builder


def check_level_search_is_the_queue_search(spec: Spec) -> None:
    props = parse_properties(spec)
    (a, a_builder), (b, b_builder) = (_searched(spec, props, by) for by in (True, False))
    assert a.configs == b.configs and a.edges == b.edges and a.parent == b.parent
    assert a_builder.index == b_builder.index == {c: i for i, c in enumerate(b.configs)}
    assert a.table is not None and b.table is None
    flat = [e for edges in b.edges for e in edges]
    assert a.table.cls.tolist() == [e.cls for e in flat]
    assert a.table.target.tolist() == [e.target for e in flat]
    assert a.table.transition.tolist() == [e.transition for e in flat]
    assert [a.table.outputs[k] for k in a.table.output.tolist()] == [e.outputs for e in flat]
    # the property evaluation reads the same columns from the table as from the edges
    from_table = Evaluator(a).edges()
    from_edges = Evaluator(b).edges()
    assert from_table.columns.keys() == from_edges.columns.keys()
    for name, column in from_table.columns.items():
        assert np.array_equal(column, from_edges.columns[name]), name
    assert all(from_table.edge(k) == from_edges.edge(k) for k in range(from_table.n))


def test_level_search_gives_the_queue_search_graph_on_the_bundled_specs() -> None:
    for path in sorted(SPEC.parent.rglob("*.yaml")):
        check_level_search_is_the_queue_search(load(path))


@settings(max_examples=100, deadline=None)
@given(specs(abstractable=True, properties=True))
def test_level_search_gives_the_queue_search_graph(spec: Spec) -> None:
    check_level_search_is_the_queue_search(spec)
