"""The abstraction is the executable's semantics: every edge is what step does."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from automaton import SupervisorState, compile, load
from tests.paths import SPEC
from tests.specgen import specs
from verify.check.abstraction import INVALID, Abstraction, build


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
