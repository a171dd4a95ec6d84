"""run_batch gives exactly what step gives, on random specs and traces."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings, target
from hypothesis import strategies as st

from automaton import Spec, UnsupportedSpecError, compile, load, loads
from automaton._batch import _COMPILED_LANES, _COMPILED_TILE, BatchRunner
from automaton._kernel import COMPILED
from tests.paths import SPEC
from tests.specgen import batches, samples_of, specs


def step_states(spec: Spec, arrays: dict[str, Any]) -> np.ndarray:
    sup = compile(spec)
    rows = []
    for row in range(arrays["x"].shape[0] if "x" in arrays else arrays["alpha"].shape[0]):
        ticks = sup.run(samples_of(spec, arrays, row))
        rows.append([sup.state_names.index(t.state) for t in ticks])
    return np.array(rows, dtype=np.int16)


@settings(max_examples=300)
@given(st.data())
def test_batch_equals_step_on_random_specs(data: st.DataObject) -> None:
    spec = data.draw(specs())
    arrays = data.draw(batches(spec))
    sup = compile(spec)
    valid = arrays.pop("valid", None)
    got = sup.run_batch(arrays, valid)
    if valid is not None:
        arrays["valid"] = valid
    expected = step_states(spec, arrays)
    np.testing.assert_array_equal(got, expected)
    # Steer the search towards traces that visit many states and change state often.
    target(float(len(np.unique(expected))), label="states visited")
    target(float((np.diff(expected, axis=1) != 0).sum()), label="state changes")


def test_batch_equals_step_on_the_bundled_spec() -> None:
    spec = load(SPEC)
    sup = compile(spec)
    rng = np.random.default_rng(7)
    n, length = 40, 300
    # Confidence that lingers in the band, dips to T_l, sits exactly on the thresholds.
    special = np.array([0.125, 0.6, np.nextafter(0.125, 1), np.nextafter(0.6, 0), 0.0, 1.0])
    alpha = np.where(
        rng.random((n, length)) < 0.2,
        rng.choice(special, (n, length)),
        rng.choice([0.3, 0.9, 0.05], (n, length)) + rng.normal(0, 0.02, (n, length)),
    )
    alpha = np.clip(alpha, -0.01, 1.01)
    arrays = {
        "alpha": alpha,
        "action": rng.integers(0, 8, (n, length)),
        "at_goal": rng.random((n, length)) < 0.5,
        "user": rng.choice(10, (n, length), p=[0.82, 0.08] + [0.0125] * 8),
    }
    got = sup.run_batch(arrays)
    for row in range(n):
        state = sup.initial()
        for j in range(length):
            sample = {
                "t": 0.1 * (j + 1),
                "alpha": float(arrays["alpha"][row, j]),
                "action": spec.inputs["action"].domain.values[arrays["action"][row, j]],  # type: ignore[union-attr]
                "at_goal": bool(arrays["at_goal"][row, j]),
                "user": spec.inputs["user"].domain.values[arrays["user"][row, j]],  # type: ignore[union-attr]
            }
            state, tick = sup.step(state, sample)
            assert sup.state_names[got[row, j]] == tick.state, (row, j)
    assert set(np.unique(got)) == set(range(len(sup.state_names)))  # every state exercised


def test_batch_defaults_and_bad_arrays() -> None:
    sup = compile(load(SPEC))
    alpha = np.full((2, 3), 0.97)
    action = np.full((2, 3), 3)
    codes = sup.run_batch({"alpha": alpha, "action": action})  # at_goal, user default
    assert [sup.state_names[c] for c in codes[0]] == ["I", "GTR", "GTR"]  # held for T_conf
    with pytest.raises(ValueError, match="needs an array for input 'action'"):
        sup.run_batch({"alpha": alpha})
    with pytest.raises(ValueError, match="unknown inputs"):
        sup.run_batch({"alpha": alpha, "action": action, "speed": alpha})
    with pytest.raises(ValueError, match="must be an integer array"):
        sup.run_batch({"alpha": alpha, "action": alpha})
    with pytest.raises(ValueError, match="shape"):
        sup.run_batch({"alpha": alpha, "action": action[:1]})
    with pytest.raises(ValueError, match="shaped"):
        sup.run_batch({"alpha": alpha[0], "action": action[0]})


def test_unsupported_comparisons_are_named() -> None:
    text = load(SPEC).source.lines
    spec_text = "\n".join(text).replace(
        "alpha >= T_h and (state == I and action == A04",
        "alpha * alpha >= T_h and (state == I and action == A04",
    )
    spec = loads(spec_text, "nonlinear.yaml")
    sup = compile(spec)
    held = [{"t": 0.1 * k, "action": "A04", "alpha": 0.99} for k in (1, 2)]
    assert sup.run(held)[-1].state == "GTR"  # step works
    with pytest.raises(UnsupportedSpecError, match="not monotone in alpha"):
        sup.run_batch({"alpha": np.ones((1, 1)), "action": np.zeros((1, 1), dtype=int)})


@settings(max_examples=100)
@given(st.data())
def test_generated_fast_path_agrees_with_reference_validation(data: st.DataObject) -> None:
    """step's generated fast paths give what the reference (slow) path gives, sample by sample."""
    spec = data.draw(specs())
    arrays = data.draw(batches(spec))
    sup = compile(spec)
    rows = samples_of(spec, arrays, 0)
    full = [s for s in rows if isinstance(s, dict)]
    lean = [{k: v for k, v in s.items() if k not in ("y", "flag")} for s in full]
    # Each variant of the trace from the initial state, so its times increase: defaults
    # written out, ints for floats, annotations; defaults omitted with a note, or with an
    # unknown field (the field count alone would not tell it from a full sample), or with a
    # key that is not a string.
    variants = [
        rows,
        [{**s, "y": 0.5, "flag": False} for s in full],
        [{**s, "_note": "x"} for s in full],
        [{**s, "t": int(s["t"] * 1000)} for s in full],
        [{**s, "_note": 1} for s in lean],
        [{**s, "zz": 0.5} for s in lean],
        [{**s, "_a": 1, "zz": 0.5, "_b": 2} for s in lean],
        [{**s, 7: "x"} for s in lean],
    ]
    for trace in variants:
        fast = slow = sup.initial()
        for sample in trace:
            fast, tick_fast = sup.step(fast, sample)
            slow, tick_slow = sup._slow_step(slow, sample)
            assert (fast, tick_fast) == (slow, tick_slow)


@pytest.mark.skipif(not COMPILED, reason="numba is not installed (pip install 'taskvet[fast]')")
@settings(max_examples=100)
@given(st.data())
def test_compiled_batch_equals_the_numpy_batch(data: st.DataObject) -> None:
    spec = data.draw(specs())
    arrays = data.draw(batches(spec))
    valid = arrays.pop("valid", None)
    runner = BatchRunner(compile(spec).rule)
    want = runner.run(arrays, valid, compiled=False)
    got = runner.run(arrays, valid, compiled=True)
    assert got.dtype == want.dtype == np.int16
    np.testing.assert_array_equal(got, want)


@pytest.mark.skipif(not COMPILED, reason="numba is not installed (pip install 'taskvet[fast]')")
@pytest.mark.parametrize("packed", [True, False])
def test_compiled_tiles_across_traces_and_ticks(packed: bool) -> None:
    # Long traces split into tiles of ticks and many traces into tiles of rows, with values
    # outside the domains (NaN, infinities, bad enum indices of both signs) on tile edges too.
    spec = load(SPEC)
    runner = BatchRunner(compile(spec).rule)
    if not packed:
        runner.packed = None
    rng = np.random.default_rng(11)
    n, length = 37, _COMPILED_TILE // _COMPILED_LANES + 808  # 2 tiles of ticks; rows: 8s, 1s
    alpha = rng.choice([0.05, 0.125, 0.5, 0.93, 0.99, np.nan, np.inf, -1.0, 2.0], (n, length))
    alpha[:, ::2] += rng.choice([0.0, 3e-17, -3e-17], (n, (length + 1) // 2))
    action = rng.integers(-2, 10, (n, length)).astype(np.int32)
    arrays = {
        "alpha": alpha.astype(np.float32) if packed else alpha,
        "action": action,
        "at_goal": rng.random((n, length)) < 0.5,
        "user": rng.integers(-1, 11, (n, length)),
    }
    valid = rng.random((n, length)) < 0.99
    want = runner.run(arrays, valid, compiled=False)
    got = runner.run(arrays, valid, compiled=True)
    np.testing.assert_array_equal(got, want)
    assert len(np.unique(want)) > 3


@pytest.mark.parametrize("compiled", [False, True] if COMPILED else [False])
def test_float32_confidence_is_compared_as_step_compares_it(compiled: bool) -> None:
    # A float32 on a threshold is compared exactly: `T_l < alpha` is false for alpha = T_l
    # (the cut just above T_l must not be rounded to float32, where it equals T_l).
    spec = load(SPEC)
    sup = compile(spec)
    on = [np.float32(spec.parameters[p].float_value) for p in ("T_l", "T_h")]
    near = [np.nextafter(x, np.float32(d)) for x in on for d in (0, 1)]
    rng = np.random.default_rng(3)
    n, length = 6, 120
    alpha = rng.choice(np.array([*on, *near, 0.5, 0.05], dtype=np.float32), (n, length))
    arrays = {
        "alpha": alpha,
        "action": rng.integers(0, 8, (n, length)),
        "at_goal": rng.random((n, length)) < 0.5,
        "user": rng.choice(10, (n, length), p=[0.9, 0.04] + [0.0075] * 8),
    }
    got = BatchRunner(sup.rule).run(arrays, None, compiled=compiled)
    values = {k: spec.inputs[k].domain.values for k in ("action", "user")}  # type: ignore[union-attr]
    for row in range(n):
        trace = [
            {
                "t": 0.1 * (j + 1),
                "alpha": float(alpha[row, j]),
                "action": values["action"][arrays["action"][row, j]],
                "at_goal": bool(arrays["at_goal"][row, j]),
                "user": values["user"][arrays["user"][row, j]],
            }
            for j in range(length)
        ]
        want = [sup.state_names.index(t.state) for t in sup.run(trace)]
        assert got[row].tolist() == want, row
