"""verify.fuzz: every drawn trace is what its model says, and failing traces shrink small."""

from __future__ import annotations

import itertools
import math
from typing import Any

import pytest
from hypothesis import HealthCheck, find, given, settings
from hypothesis import strategies as st

from automaton import (
    BadLine,
    Spec,
    Supervisor,
    TaskvetError,
    UnsupportedSpecError,
    compile,
    load,
    loads,
)
from automaton.model import BoolDomain, EnumDomain, RealDomain
from tests.paths import SPEC
from tests.specgen import specs
from verify.fuzz.strategies import (
    ANNOTATION,
    CONFIDENCE_MODELS,
    INVALID_KINDS,
    Sample,
    confidence,
    invalid_sample,
    task_shape,
    task_traces,
    traces,
)

BUNDLED = load(SPEC)
SUP = compile(BUNDLED)
SHAPE = task_shape(BUNDLED)
FIND = settings(derandomize=True, database=None, max_examples=2000)

# What Supervisor.step says for each kind of invalid sample.
REASONS: dict[str, tuple[str, ...]] = {
    "bad_type": ("expected a number", "expected one of", "expected true or false"),
    "missing": ("missing",),
    "nan": ("is not a finite number",),
    "inf": ("is not a finite number",),
    "out_of_range": ("is below the minimum", "is above the maximum"),
    "unknown_enum": ("unknown value",),
    "unknown_field": ("unknown field",),
    "t_not_increasing": ("does not increase",),
}


def assert_well_formed(spec: Spec, sup: Supervisor, trace: list[Sample]) -> None:
    """Valid samples validate and step as valid; each invalid one steps with its reason."""
    state = sup.initial()
    last_t = -math.inf
    for k, sample in enumerate(trace):
        _, _, reason = sup.validate(sample, state.last_t)
        state, tick = sup.step(state, sample)
        if isinstance(sample, BadLine):
            assert tick.invalid == sample.reason, k
            continue
        kind = sample.get(ANNOTATION)
        if kind is None:
            assert reason is None, (k, sample, reason)
            assert tick.invalid is None
            assert set(sample) == {"t", *spec.inputs}
            assert type(sample["t"]) is float and sample["t"] > last_t
            last_t = sample["t"]
        else:
            assert kind in REASONS, kind
            assert tick.invalid is not None and reason == tick.invalid, (k, sample)
            assert any(r in tick.invalid for r in REASONS[kind]), (kind, tick.invalid)
            if tick.t is not None:
                last_t = tick.t


def alpha_trace(alphas: list[float], action: str = "A01") -> list[dict[str, Any]]:
    return [
        {"t": (k + 1) / 10, "action": action, "alpha": a, "at_goal": False, "user": "none"}
        for k, a in enumerate(alphas)
    ]


def in_domain(spec: Spec, sample: dict[str, Any]) -> bool:
    for name, inp in spec.inputs.items():
        d, v = inp.domain, sample[name]
        if isinstance(d, RealDomain):
            if type(v) is not float or not (math.isfinite(v) and d.min <= v <= d.max):
                return False
        elif isinstance(d, EnumDomain):
            if v not in d.values:
                return False
        elif isinstance(d, BoolDomain) and v not in (True, False):
            return False
    return True


# --------------------------------------------------------------------------- well-formed


@given(traces(BUNDLED, min_ticks=3, max_ticks=40, invalid=True))
@settings(max_examples=150)
def test_generic_traces_are_well_formed(trace: list[Sample]) -> None:
    assert 3 <= len(trace) <= 40
    assert_well_formed(BUNDLED, SUP, trace)


@given(traces(BUNDLED, max_ticks=30))
@settings(max_examples=60)
def test_generic_traces_without_invalid_are_all_valid(trace: list[Sample]) -> None:
    assert all(isinstance(s, dict) and ANNOTATION not in s for s in trace)
    assert all(in_domain(BUNDLED, s) for s in trace)  # type: ignore[arg-type]
    ticks = SUP.run(trace)
    assert all(t.invalid is None for t in ticks)


@given(st.data())
@settings(max_examples=40, suppress_health_check=[HealthCheck.too_slow])
def test_generic_traces_for_random_specs(data: st.DataObject) -> None:
    spec = data.draw(specs())
    sup = compile(spec)
    trace = data.draw(traces(spec, max_ticks=25, invalid=True))
    assert 1 <= len(trace) <= 25
    assert_well_formed(spec, sup, trace)


@given(task_traces(BUNDLED, max_ticks=150))
@settings(max_examples=100)
def test_task_traces_are_well_formed(trace: list[Sample]) -> None:
    assert 1 <= len(trace) <= 150
    assert_well_formed(BUNDLED, SUP, trace)
    valid = [s for s in trace if isinstance(s, dict) and ANNOTATION not in s]
    assert all(in_domain(BUNDLED, s) for s in valid)
    times = [s["t"] for s in valid]
    assert times == sorted(times) and len(set(times)) == len(times)


@pytest.mark.parametrize("kind", INVALID_KINDS)
def test_every_invalid_kind_is_recognised(kind: str) -> None:
    strategy = invalid_sample(BUNDLED, 0.2, last_t=0.1, kinds=[kind])
    seen: list[Sample] = []

    @given(strategy)
    @settings(max_examples=30)
    def check(sample: Sample) -> None:
        seen.append(sample)
        state, _ = SUP.step(SUP.initial(), {"t": 0.1, "action": "A01", "alpha": 0.9})
        _, tick = SUP.step(state, sample)
        assert tick.invalid is not None
        if kind == "bad_line":
            assert isinstance(sample, BadLine) and tick.invalid == sample.reason
        else:
            assert isinstance(sample, dict) and sample[ANNOTATION] == kind
            assert any(r in tick.invalid for r in REASONS[kind]), tick.invalid

    check()
    assert seen


def test_invalid_kinds_a_spec_cannot_have_are_refused() -> None:
    text = SPEC.read_text().replace("    min: 0\n    max: 1\n", "")
    unbounded = loads(text, "unbounded.yaml")
    with pytest.raises(TaskvetError, match="no kind of invalid sample"):
        invalid_sample(unbounded, 0.1, kinds=["out_of_range"])
    with pytest.raises(TaskvetError, match="unknown invalid kind 'typo'"):
        invalid_sample(BUNDLED, 0.1, kinds=["typo"])
    with pytest.raises(TaskvetError, match="no kind"):
        invalid_sample(BUNDLED, 0.1, kinds=["t_not_increasing"])  # nothing accepted before


def test_bad_arguments_are_one_line_errors() -> None:
    with pytest.raises(TaskvetError, match="min_ticks <= max_ticks"):
        traces(BUNDLED, min_ticks=5, max_ticks=2)
    with pytest.raises(TaskvetError, match="unknown confidence model 'wobble'"):
        confidence(BUNDLED, "wobble")
    with pytest.raises(TaskvetError, match="unknown confidence model"):
        task_traces(BUNDLED, models=["jitter", "wobble"])


# --------------------------------------------------------------------------- the task shape


def test_task_shape_is_read_from_guards_not_names() -> None:
    assert (SHAPE.confidence, SHAPE.low, SHAPE.high) == ("alpha", 0.125, 0.93)
    assert (SHAPE.tolerance_timer, SHAPE.tolerance) == ("band", 24)  # 2.4 s > M_tol 2.3 s
    assert SHAPE.attention == ("ERR", "UI")
    assert SHAPE.answers["ERR"] == ("ack",)
    # Renamed parameters, inputs and timer, other values: the same shape, other numbers.
    text = (
        SPEC.read_text()
        .replace("T_l", "LOW")
        .replace("T_h", "HIGH")
        .replace("M_tol", "WAIT")
        .replace("alpha", "conf")
        .replace("band", "unsure")
        .replace("LOW: 0.125", "LOW: 0.2")
        .replace("HIGH: 0.93", "HIGH: 0.75")
        .replace("WAIT: 2.3", "WAIT: 0.45")
        .replace("T_l >= 1 / 8", "LOW >= 1 / 8")
    )
    shape = task_shape(loads(text, "renamed.yaml"))
    assert (shape.confidence, shape.low, shape.high) == ("conf", 0.2, 0.75)
    assert (shape.tolerance_timer, shape.tolerance) == ("unsure", 5)  # 0.5 s > 0.45 s


def test_a_spec_without_a_compared_real_is_not_a_task() -> None:
    spec = loads(
        "taskvet: 1\nname: plain\nperiod: 1\ninputs: {e: {type: enum, values: [a, b]}}\n"
        "outputs: {}\nstates: {S: {initial: true, outputs: {}}, T: {outputs: {}}}\n"
        "on_invalid: S\ntransitions:\n  - {from: S, to: T, when: e == b}\n",
        "plain.yaml",
    )
    with pytest.raises(UnsupportedSpecError, match=r"use verify\.fuzz\.traces"):
        task_traces(spec)
    trace = find(traces(spec), lambda tr: len(tr) == 1, settings=FIND)
    assert trace == [{"t": 1.0, "e": "a"}]


def test_generic_values_favour_the_compared_constants() -> None:
    # The doubles at and just below T_l and T_h are drawn, which a uniform draw never hits.
    for value in (0.125, math.nextafter(0.125, 0), 0.93, math.nextafter(0.93, 0)):
        found = find(
            traces(BUNDLED, max_ticks=3),
            lambda tr, v=value: any(s["alpha"] == v for s in tr),  # type: ignore[misc, index]
            settings=FIND,
        )
        assert len(found) == 1
    # A sample is held long enough for the band timer to pass M_tol.
    found = find(
        traces(BUNDLED, max_ticks=40),
        lambda tr: any(t.transition == "uncertain_too_long" for t in SUP.run(tr)),
        settings=FIND,
    )
    assert len(found) == 24


# --------------------------------------------------------------------------- confidence models


def _values(model: str, ticks: int = 12) -> st.SearchStrategy[list[float]]:
    return confidence(BUNDLED, model, ticks)


def _finite_in_bounds(values: list[float]) -> bool:
    return all(type(v) is float and math.isfinite(v) and 0.0 <= v <= 1.0 for v in values)


@given(_values("jitter"))
@settings(max_examples=40)
def test_jitter_stays_in_bounds(values: list[float]) -> None:
    assert len(values) == 12 and _finite_in_bounds(values)


@given(_values("dropout"))
@settings(max_examples=40)
def test_dropout_goes_to_err(values: list[float]) -> None:
    assert len(values) == 12 and _finite_in_bounds(values)
    assert any(v <= SHAPE.low for v in values)
    ticks = SUP.run(alpha_trace(values))
    first = next(k for k, v in enumerate(values) if v <= SHAPE.low)
    assert ticks[first].state == "ERR"


@given(_values("spike"))
@settings(max_examples=40)
def test_a_spike_is_one_or_two_ticks_on_the_other_side(values: list[float]) -> None:
    confident = [v >= SHAPE.high for v in values]
    base = confident[0] if values.count(values[0]) > 2 else not confident[0]
    odd = [k for k, c in enumerate(confident) if c != base]
    assert 1 <= len(odd) <= 2 and odd[-1] - odd[0] == len(odd) - 1


@given(_values("hover_over"))
@settings(max_examples=30)
def test_hover_just_over_m_tol_reaches_ui(values: list[float]) -> None:
    assert len(values) == 1 + SHAPE.tolerance  # type: ignore[operator]
    ticks = SUP.run(alpha_trace(values))
    assert [t.state for t in ticks[:-1]] == ["I"] * (len(ticks) - 1)
    assert ticks[-1].state == "UI" and ticks[-1].transition == "uncertain_too_long"


@given(_values("hover_under"))
@settings(max_examples=30)
def test_hover_just_under_m_tol_does_not(values: list[float]) -> None:
    assert len(values) == SHAPE.tolerance
    ticks = SUP.run(alpha_trace(values))
    assert all(t.state == "I" for t in ticks)
    assert ticks[-1].timers["band"] == 2.3  # exactly M_tol: not past it


@given(_values("oscillate", 16))
@settings(max_examples=30)
def test_oscillation_crosses_t_h(values: list[float]) -> None:
    above = [v >= SHAPE.high for v in values]
    assert any(above) and not all(above)
    assert all(abs(v - SHAPE.high) <= 0.05 + 1e-12 for v in values)


@given(_values("drift", 16))
@settings(max_examples=30)
def test_drift_is_monotone(values: list[float]) -> None:
    steps = [b - a for a, b in itertools.pairwise(values)]
    assert all(s >= -1e-12 for s in steps) or all(s <= 1e-12 for s in steps)


@pytest.mark.parametrize("model", CONFIDENCE_MODELS)
def test_each_model_can_run_alone_in_task_traces(model: str) -> None:
    @given(task_traces(BUNDLED, max_ticks=60, models=[model], invalid=False))
    @settings(max_examples=10)
    def check(trace: list[Sample]) -> None:
        assert_well_formed(BUNDLED, SUP, trace)

    check()


# --------------------------------------------------------------------------- task behaviour


def _states(trace: list[Sample]) -> list[str]:
    return [t.state for t in SUP.run(trace)]


AUTONOMOUS = ["go_to_ring", "grasp", "go_to_target", "release", "end"]


def _collect(strategy: st.SearchStrategy[list[Sample]], n: int = 120) -> list[list[Sample]]:
    """Traces drawn by a passing test run (derandomized: the same ones every run)."""
    seen: list[list[Sample]] = []

    @given(strategy)
    @settings(max_examples=n, database=None)
    def collect(trace: list[Sample]) -> None:
        seen.append(trace)

    collect()
    return seen


def test_the_nominal_progression_completes_the_task() -> None:
    drawn = _collect(task_traces(BUNDLED, invalid=False, confusion=False, models=["jitter"]))
    for trace in drawn:
        order = [SHAPE.actions.index(s["action"]) for s in trace]  # type: ignore[index]
        assert order[0] == 0  # the task starts at its first action
        assert all(b - a in (-1, 0, 1, 2) for a, b in itertools.pairwise(order))
        taken = [t.transition for t in SUP.run(trace) if t.transition is not None]
        assert set(taken) <= set(AUTONOMOUS)  # confident readings only: no ERR, no UI
    # Random draws rarely complete all five steps (out-of-order phases are drawn too); the
    # strategy can, and hypothesis's search finds such a trace.
    whole = find(
        task_traces(BUNDLED, invalid=False, confusion=False, models=["jitter"]),
        lambda tr: [t.transition for t in SUP.run(tr) if t.transition is not None] == AUTONOMOUS,
        settings=FIND,
    )
    assert len(whole) >= len(AUTONOMOUS)  # one tick at least per step


def test_operator_answers_land_in_err_and_ui() -> None:
    def recovered(tr: list[Sample]) -> bool:
        ticks = SUP.run(tr)
        names = [t.transition for t in ticks]
        return "ack_error" in names and any(n is not None and n.startswith("ui_") for n in names)

    trace = find(task_traces(BUNDLED, max_ticks=30, invalid=False), recovered, settings=FIND)
    # ERR, ack, answer: 3 at best; the shrinker may stop in a local minimum a little above.
    assert len(trace) <= 10
    assert "ack" in [s["user"] for s in trace]  # type: ignore[index]
    answered = 0
    for trace in _collect(task_traces(BUNDLED, invalid=False), 60):
        for s, tick in zip(trace[1:], SUP.run(trace), strict=False):
            if tick.state in SHAPE.attention and s["user"] != "none":  # type: ignore[index]
                answered += 1
                assert s["user"] in SHAPE.answers[tick.state]  # type: ignore[index]
    assert answered >= 20


def test_out_of_order_phases_and_misclassifications_happen() -> None:
    backwards = misclassified = 0
    for trace in _collect(task_traces(BUNDLED, invalid=False, confusion=False), 60):
        order = [SHAPE.actions.index(s["action"]) for s in trace]  # type: ignore[index]
        backwards += any(b < a for a, b in itertools.pairwise(order))
    for trace in _collect(task_traces(BUNDLED, invalid=False), 60):
        order = [SHAPE.actions.index(s["action"]) for s in trace]  # type: ignore[index]
        # A one-tick excursion to another action and back: a misclassification.
        misclassified += any(
            a == c != b for a, b, c in zip(order, order[1:], order[2:], strict=False)
        )
    assert backwards >= 5 and misclassified >= 5, (backwards, misclassified)


def test_timing_jitter_and_t_not_increasing() -> None:
    off_grid = late = 0
    for trace in _collect(task_traces(BUNDLED), n=400):
        valid = [s for s in trace if isinstance(s, dict) and ANNOTATION not in s]
        off_grid += any(abs(s["t"] * 10 - round(s["t"] * 10)) > 1e-9 for s in valid)
        for s, tick in zip(trace, SUP.run(trace), strict=True):
            if isinstance(s, dict) and s.get(ANNOTATION) == "t_not_increasing":
                late += 1
                assert "does not increase" in str(tick.invalid)
    assert off_grid >= 50 and late >= 1, (off_grid, late)


def test_no_jitter_no_invalid_gives_grid_times() -> None:
    @given(task_traces(BUNDLED, max_ticks=50, invalid=False, jitter=False))
    @settings(max_examples=20)
    def check(trace: list[Sample]) -> None:
        assert [s["t"] for s in trace] == [(k + 1) / 10 for k in range(len(trace))]  # type: ignore[index]

    check()


# --------------------------------------------------------------------------- shrinking


def _shrunk(strategy: st.SearchStrategy[list[Sample]], fails: Any) -> list[Sample]:
    """Run a property that fails on purpose; return the trace hypothesis reports last."""
    failing: list[list[Sample]] = []

    @given(strategy)
    @settings(max_examples=300, database=None)
    def prop(trace: list[Sample]) -> None:
        if fails(trace):
            failing.append(trace)
            raise AssertionError("found")

    with pytest.raises(AssertionError, match="found"):
        prop()
    return failing[-1]


def test_a_failing_property_shrinks_to_a_minimal_task_trace() -> None:
    trace = _shrunk(task_traces(BUNDLED, max_ticks=60), lambda tr: "ERR" in _states(tr))
    assert len(trace) == 1 and _states(trace) == ["ERR"]
    trace = _shrunk(
        task_traces(BUNDLED, max_ticks=60, models=["jitter", "dropout", "spike"]),
        lambda tr: "UI" in _states(tr),
    )
    assert len(trace) <= 3  # into ERR, the acknowledgement, (an answer)
    assert _states(trace)[-1] == "UI"


def test_a_failing_property_shrinks_to_one_generic_sample() -> None:
    trace = _shrunk(traces(BUNDLED, max_ticks=60), lambda tr: "ERR" in _states(tr))
    assert len(trace) == 1 and _states(trace) == ["ERR"]


def test_a_timeout_shrinks_to_the_hover_length() -> None:
    trace = _shrunk(
        task_traces(BUNDLED, max_ticks=30, invalid=False, models=["hover_over", "jitter"]),
        lambda tr: any(t.transition == "uncertain_too_long" for t in SUP.run(tr)),
    )
    assert len(trace) == 1 + SHAPE.tolerance  # type: ignore[operator]


# --------------------------------------------------------------------------- determinism


def _drawn(strategy: st.SearchStrategy[list[Sample]]) -> list[str]:
    seen: list[str] = []

    @given(strategy)
    @settings(max_examples=25, derandomize=True, database=None)
    def collect(trace: list[Sample]) -> None:
        seen.append(repr(trace))

    collect()
    return seen


def test_derandomized_draws_are_the_same_every_run() -> None:
    for strategy in (traces(BUNDLED, invalid=True), task_traces(BUNDLED, max_ticks=80)):
        first = _drawn(strategy)
        assert len(set(first)) > 10
        assert _drawn(strategy) == first
