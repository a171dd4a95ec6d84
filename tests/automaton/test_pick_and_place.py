"""specs/pick_and_place.yaml behaves exactly as its comments say, at its own thresholds (read
from the spec, so the tests follow a retuned T_h, M_tol or T_conf)."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from automaton import BadLine, Supervisor, Tick, compile, load
from tests.paths import SPEC


@functools.cache
def _bundled() -> Supervisor:
    return compile(load(SPEC))


_PARAMS = {k: p.value for k, p in load(SPEC).parameters.items()}
_PERIOD = load(SPEC).period
T_L, T_H = float(_PARAMS["T_l"]), float(_PARAMS["T_h"])
M_TOL = float(_PARAMS["M_tol"])
HOLD = math.ceil(_PARAMS["T_conf"] / _PERIOD)  # ticks a reading must hold before the arm acts
BAND_TICKS = math.floor(_PARAMS["M_tol"] / _PERIOD)  # band ticks that stay; one more asks
HIGH = (1 + T_H) / 2  # a confident reading


@pytest.fixture(scope="module")
def sup() -> Supervisor:
    return _bundled()


def run(sup: Supervisor, rows: Iterable[dict[str, Any]], start: float = 0.0) -> list[Tick]:
    samples = []
    for k, row in enumerate(rows, start=1):
        samples.append({"t": round(start + 0.1 * k, 10), "action": "A01", "alpha": HIGH, **row})
    return sup.run(samples)


def states(ticks: list[Tick]) -> list[str]:
    return [t.state for t in ticks]


def to_state(sup: Supervisor, target: str) -> list[dict[str, Any]]:
    """Samples that drive the supervisor from I to ``target`` along the nominal path, each
    reading held for ``HOLD`` ticks."""
    path = [
        ("GTR", {"action": "A04"}),
        ("G", {"action": "A05", "at_goal": True}),
        ("GTT", {"action": "A06"}),
        ("R", {"action": "A07", "at_goal": True}),
        ("End", {"action": "A08"}),
    ]
    rows: list[dict[str, Any]] = []
    for name, row in path:
        if target == "I":
            break
        rows += [row] * HOLD
        if name == target:
            break
    return rows


def test_nominal_run(sup: Supervisor) -> None:
    ticks = run(sup, to_state(sup, "End"))
    steps = ticks[HOLD - 1 :: HOLD]  # each step on the last tick of its held reading
    assert states(steps) == ["GTR", "G", "GTT", "R", "End"]
    assert [t.transition for t in steps] == [
        "go_to_ring",
        "grasp",
        "go_to_target",
        "release",
        "end",
    ]
    assert all(t.transition is None for k, t in enumerate(ticks) if k % HOLD != HOLD - 1)
    assert steps[0].outputs == {"goal": "ring", "gripper": "open", "speed": HIGH}
    assert steps[1].outputs == {"goal": "ring", "gripper": "closed", "speed": 0.0}
    assert steps[3].outputs == {"goal": "target", "gripper": "open", "speed": 0.0}
    assert steps[4].outputs == {"goal": "home", "gripper": "open", "speed": HIGH}


@pytest.mark.parametrize("target", ["GTR", "G", "GTT", "R", "End"])
def test_one_tick_short_of_the_hold_does_not_move(sup: Supervisor, target: str) -> None:
    rows = to_state(sup, target)[:-1]
    ticks = run(sup, rows)
    assert ticks[-1].state != target and ticks[-1].transition is None
    assert run(sup, [*rows, rows[-1]])[-1].state == target


def test_a_confident_misreading_between_readings_restarts_the_hold(sup: Supervisor) -> None:
    rows = [{"action": "A04"}] * (HOLD - 1) + [{"action": "A06"}] + [{"action": "A04"}] * (HOLD - 1)
    assert "GTR" not in states(run(sup, rows))
    assert run(sup, [*rows, {"action": "A04"}])[-1].state == "GTR"


@pytest.mark.parametrize("target", ["I", "GTR", "G", "GTT", "R", "End"])
def test_band_samples_up_to_m_tol_stay_the_next_asks(sup: Supervisor, target: str) -> None:
    rows = to_state(sup, target)
    # Keep the action of the state reached, so nothing but the band timer can fire.
    action = {"I": "A01", "GTR": "A04", "G": "A05", "GTT": "A06", "R": "A07", "End": "A08"}
    n = BAND_TICKS
    band = [{"action": action[target], "alpha": 0.3}] * (n + 1)
    ticks = run(sup, rows + band)
    assert ticks[len(rows) - 1].state == target if rows else True
    in_band = ticks[len(rows) :]
    assert states(in_band[:n]) == [target] * n
    assert in_band[n - 1].timers["band"] == M_TOL  # exactly: n ticks of the period
    assert in_band[n].state == "UI" and in_band[n].transition == "uncertain_too_long"
    assert in_band[n].timers["band"] == float(_PERIOD * (n + 1))


def test_band_restarts_when_confidence_returns(sup: Supervisor) -> None:
    rows = [{"alpha": 0.3}] * 15 + [{"alpha": T_H}] + [{"alpha": 0.3}] * BAND_TICKS
    ticks = run(sup, rows)
    assert ticks[15].timers["band"] == 0.0
    assert "UI" not in states(ticks)


def test_threshold_boundaries(sup: Supervisor) -> None:
    # alpha equal to T_h is trusted; just below is not.
    at = [{"action": "A04", "alpha": T_H}] * HOLD
    assert run(sup, at)[-1].state == "GTR"
    below = math.nextafter(T_H, 0)
    assert run(sup, [*at[1:], {"action": "A04", "alpha": below}])[-1].state == "I"
    # alpha equal to T_l is an error; just above is in the band.
    tick = run(sup, [{"alpha": 0.125}])[0]
    assert tick.state == "ERR" and tick.transition == "low_confidence"
    above = math.nextafter(0.125, 1)
    tick = run(sup, [{"alpha": above}])[0]
    assert tick.state == "I" and tick.timers["band"] == 0.1


def test_low_confidence_from_every_state(sup: Supervisor) -> None:
    for target in ["I", "GTR", "G", "GTT", "R", "End"]:
        ticks = run(sup, [*to_state(sup, target), {"alpha": 0.1}])
        assert ticks[-1].state == "ERR"
        assert ticks[-1].outputs["speed"] == 0.0
    # From ERR itself (ERR included) and from UI.
    ticks = run(sup, [{"alpha": 0.0}, {"alpha": 0.05, "user": "ack"}])
    assert states(ticks) == ["ERR", "ERR"]
    assert ticks[1].transition == "low_confidence"


def test_error_hold_and_acknowledgement(sup: Supervisor) -> None:
    rows = [*to_state(sup, "GTT"), {"action": "A06", "alpha": 0.1}, {"action": "A06"}]
    ticks = run(sup, rows)
    err = ticks[-2]
    assert err.state == "ERR"
    # ERR holds goal and gripper, stops the arm.
    assert err.outputs == {"goal": "target", "gripper": "closed", "speed": 0.0}
    assert ticks[-1].state == "ERR"  # confidence back, but only the surgeon leaves ERR
    ticks = run(sup, [*rows, {"user": "ack", "alpha": 0.3}, {"user": "A06"}])
    assert states(ticks[-2:]) == ["UI", "GTT"]
    assert ticks[-2].transition == "ack_error" and ticks[-2].timers["band"] == 0.0
    assert ticks[-2].outputs == {"goal": "target", "gripper": "closed", "speed": 0.0}


@pytest.mark.parametrize(
    ("user", "state"),
    [
        ("A01", "I"),
        ("A02", "I"),
        ("A03", "I"),
        ("A04", "GTR"),
        ("A05", "G"),
        ("A06", "GTT"),
        ("A07", "R"),
        ("A08", "End"),
        ("none", "UI"),
        ("ack", "UI"),
    ],
)
def test_user_input_in_ui(sup: Supervisor, user: str, state: str) -> None:
    n = BAND_TICKS + 1
    rows = [{"alpha": 0.3}] * n + [{"alpha": 0.3, "user": user}]
    ticks = run(sup, rows)
    assert ticks[n - 1].state == "UI"
    assert ticks[n].state == state
    if state != "UI":
        assert ticks[n].timers["band"] == 0.0  # the surgeon's command resets the band timer


def test_ui_does_not_ask_again_and_user_beats_timer(sup: Supervisor) -> None:
    rows = [{"alpha": 0.3}] * 40
    assert states(run(sup, rows))[BAND_TICKS:] == ["UI"] * (40 - BAND_TICKS)
    # In UI the band timer keeps counting, but the surgeon's command wins (rule 4 before 5).
    ticks = run(sup, [*rows, {"alpha": 0.3, "user": "A04"}])
    assert ticks[-1].state == "GTR"


def test_autonomous_moves_need_confidence_and_goal(sup: Supervisor) -> None:
    rows = to_state(sup, "GTR")
    below = math.nextafter(T_H, 0)
    for row in ({"action": "A05", "at_goal": False},
                {"action": "A05", "at_goal": True, "alpha": below},
                {"action": "A06", "at_goal": True}):  # no skipping
        assert run(sup, [*rows, *[row] * HOLD])[-1].state == "GTR", row
    assert run(sup, [*rows, *[{"action": "A05", "at_goal": True}] * HOLD])[-1].state == "G"


@pytest.mark.parametrize(
    ("sample", "reason"),
    [
        ({"action": "A04", "alpha": float("nan")}, "alpha: nan is not a finite number"),
        ({"action": "A04", "alpha": 1.5}, "alpha: 1.5 is above the maximum 1.0"),
        ({"action": "A04", "alpha": -0.1}, "alpha: -0.1 is below the minimum 0.0"),
        ({"action": "A04", "alpha": "high"}, "alpha: expected a number, got the string 'high'"),
        ({"action": "A04", "alpha": None}, "alpha: expected a number, got null"),
        ({"action": "A04", "alpha": True}, "alpha: expected a number, got true"),
        ({"action": "A09", "alpha": 0.9}, "action: unknown value 'A09'"),
        ({"action": 4, "alpha": 0.9}, "action: expected one of A01"),
        ({"alpha": 0.9}, "action: missing, and the input has no default"),
        ({"action": "A04", "alpha": 0.9, "at_goal": 1}, "at_goal: expected true or false"),
        ({"action": "A04", "alpha": 0.9, "usr": "ack"}, "usr: unknown field"),
    ],
)
def test_invalid_samples_fail_safe(sup: Supervisor, sample: dict[str, Any], reason: str) -> None:
    state = sup.initial()
    for k in range(HOLD):
        state, first = sup.step(state, {"t": 0.1 * (k + 1), "action": "A04", "alpha": HIGH})
    assert first.state == "GTR"
    state, tick = sup.step(state, {"t": 0.1 * (HOLD + 1), **sample})
    assert tick.state == "ERR" and tick.invalid is not None and reason in tick.invalid
    assert tick.outputs == {"goal": "ring", "gripper": "open", "speed": 0.0}
    assert set(tick.timers.values()) == {0.0} and tick.transition is None
    # Processing goes on with the next sample.
    state, after = sup.step(
        state, {"t": 0.1 * (HOLD + 2), "action": "A04", "alpha": HIGH, "user": "ack"})
    assert after.state == "UI" and after.invalid is None


def test_time_must_increase(sup: Supervisor) -> None:
    state = sup.initial()
    state, _ = sup.step(state, {"t": 1.0, "action": "A01", "alpha": 0.9})
    for bad, reason in [
        (1.0, "does not increase"),
        (0.5, "does not increase"),
        ("1.1", "expected a number"),
        (float("inf"), "not a finite number"),
    ]:
        state, tick = sup.step(state, {"t": bad, "action": "A01", "alpha": 0.9})
        assert tick.state == "ERR" and tick.invalid is not None and reason in tick.invalid
    state, tick = sup.step(state, {"action": "A01", "alpha": 0.9})
    assert tick.invalid is not None and "t: missing" in tick.invalid
    state, tick = sup.step(state, {"t": 1.1, "action": "A01", "alpha": 0.9})
    assert tick.invalid is None


def test_bad_lines_and_non_objects(sup: Supervisor) -> None:
    ticks = sup.run([BadLine("not valid JSON"), [1, 2], {"t": 0.3, "action": "A01", "alpha": 0.9}])
    assert [t.state for t in ticks] == ["ERR", "ERR", "ERR"]
    assert ticks[0].invalid == "not valid JSON"
    assert ticks[1].invalid is not None and "must be a JSON object" in ticks[1].invalid
    assert ticks[2].invalid is None and ticks[2].tick == 2


def test_step_is_pure(sup: Supervisor) -> None:
    state = sup.initial()
    sample = {"t": 0.1, "action": "A04", "alpha": 0.9}
    a, tick_a = sup.step(state, sample)
    b, tick_b = sup.step(state, sample)
    assert a == b and tick_a == tick_b and state == sup.initial()


def test_set_override_moves_the_threshold() -> None:
    sup = compile(load(SPEC, overrides={"T_h": "0.7"}))
    rows = [{"action": "A04", "alpha": 0.65, "t": 0.1}]
    assert sup.run(rows)[0].state == "I"
    sup = compile(load(SPEC, overrides={"M_tol": "0.5"}))
    ticks = sup.run([{"t": 0.1 * (k + 1), "action": "A01", "alpha": 0.3} for k in range(6)])
    assert [t.state for t in ticks] == ["I"] * 5 + ["UI"]


def test_huge_integers_are_invalid_not_crashes(sup: Supervisor) -> None:
    state = sup.initial()
    state, tick = sup.step(state, {"t": 0.1, "action": "A04", "alpha": 10**400})
    assert tick.state == "ERR" and tick.invalid is not None and "too large" in tick.invalid
    state, tick = sup.step(state, {"t": 10**400, "action": "A04", "alpha": 1})
    assert tick.state == "ERR" and tick.invalid is not None and "t: " in tick.invalid
    state, tick = sup.step(state, {"t": 1, "action": "A04", "alpha": 1, "user": "ack"})
    assert tick.state == "UI" and tick.invalid is None and tick.t == 1.0


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner),
    max_leaves=8,
)
FIELD_VALUES = st.one_of(
    JSON,
    st.sampled_from(["A04", "A05", "ack", "none", T_H, T_L, 1.0, 0.0, True, False]),
    st.integers(-(10**400), 10**400),
)


@settings(max_examples=500)
@given(
    st.lists(
        st.one_of(
            JSON,
            st.dictionaries(
                st.sampled_from(["t", "action", "alpha", "at_goal", "user", "_note", "usr"]),
                FIELD_VALUES,
            ),
        ),
        max_size=20,
    )
)
def test_step_never_raises_and_drops_nothing(samples: list[Any]) -> None:
    sup = _bundled()
    ticks = sup.run(samples)
    assert len(ticks) == len(samples)
    for k, tick in enumerate(ticks):
        assert tick.tick == k
        assert tick.state in sup.state_names
        assert (tick.invalid is None) or tick.state == "ERR"
        if tick.invalid is None:
            assert isinstance(samples[k], dict) and isinstance(tick.t, float)
