"""``include_initial: true``: properties judged from the initial configuration on.

A lamp that starts dark and toggles on ``press`` tells the two readings apart: from the first
sample a press may already have lit it; from the start it is dark. Each kind is checked both
ways, against its LTL twin under the same reading, and for what the monitors and the Promela
export leave alone.
"""

from __future__ import annotations

import pytest

from automaton import loads
from verify.check.checker import check
from verify.fuzz.monitor import monitorable
from verify.logic.properties import parse_assumptions, parse_properties
from verify.spin.model import exported

LAMP = """
taskvet: 1
name: lamp
period: 1
inputs:
  press: {type: bool}
  level: {type: real, min: 0, max: 1}
outputs:
  light: {type: bool}
  glow: {type: real, min: 0, max: 1}
states:
  off: {initial: true, outputs: {light: false, glow: 0}}
  on: {outputs: {light: true, glow: level}}
on_invalid: off
transitions:
  - {name: switch_on, from: off, to: on, when: press}
  - {name: switch_off, from: on, to: off, when: press}
assumptions:
  - {name: presses, ltl: G F press}
properties:
"""

CASES = [
    # (property without the key, verdict from the first sample, verdict from the start)
    ("{ltl: not light}", "fails", "holds"),
    ("{invariant: not light}", "fails", "fails"),
    ("{reachable: not light and state == off}", "holds", "holds"),
    ("{precedence: {before: not light, then: light}}", "fails", "holds"),
    ("{response: {if: not light, then: light, within: 1 ticks}}", "fails", "fails"),
    ("{leads_to: {if: not light, then: light}, assumptions: [presses]}", "holds", "holds"),
    ("{invariant: light, assumptions: [presses]}", "fails", "fails"),
]


def _results(*entries: str) -> dict[str, object]:
    text = LAMP + "".join(f"  - {e[:-1]}, name: p{k}}}\n" for k, e in enumerate(entries))
    return {r.name: r for r in check(loads(text, "lamp.yaml")).results}


@pytest.mark.parametrize(("entry", "plain", "started"), CASES)
def test_each_kind_from_the_first_sample_and_from_the_start(
    entry: str, plain: str, started: str
) -> None:
    got = _results(entry, entry[:-1] + ", include_initial: true}")
    assert (got["p0"].status, got["p1"].status) == (plain, started)  # type: ignore[attr-defined]


def test_a_violation_of_the_initial_configuration_has_no_sample() -> None:
    got = _results("{invariant: light, include_initial: true}",
                   "{invariant: light, include_initial: true, assumptions: [presses]}",
                   "{reachable: not light, include_initial: true}")
    plain, fair, reach = got["p0"], got["p1"], got["p2"]
    assert plain.message == "violated in the initial configuration"  # type: ignore[attr-defined]
    assert plain.counterexample.steps == ()  # type: ignore[attr-defined]
    # Under an assumption the run still starts there, and loops on samples after it.
    assert fair.message.startswith("violated in the initial configuration, on a run that "  # type: ignore[attr-defined]
                                   "satisfies its assumptions")
    assert fair.counterexample.loop_start is not None  # type: ignore[attr-defined]
    assert reach.message == "the initial configuration satisfies it"  # type: ignore[attr-defined]


def test_an_invariant_agrees_with_its_ltl_twin_from_the_start() -> None:
    for body in ("not light", "state == off or light", "glow == 0 -> not light"):
        got = _results(f"{{invariant: '{body}', include_initial: true}}",
                       f"{{ltl: 'G ({body})', include_initial: true}}")
        assert got["p0"].status == got["p1"].status, body  # type: ignore[attr-defined]


def test_monitors_and_the_export_leave_the_initial_configuration_to_check() -> None:
    spec = loads(LAMP + "  - {name: a, invariant: not light, include_initial: true}\n"
                 "  - {name: b, invariant: not light}\n", "lamp.yaml")
    props = parse_properties(spec)
    assert [monitorable(p) for p in props] == [False, True]
    assert [p.name for p in exported(props, parse_assumptions(spec))] == ["b"]
