"""Bad specs get every problem at once, located as FILE:LINE:COL with the key path."""

from __future__ import annotations

import textwrap

import pytest

from automaton import SpecError, loads

GOOD = textwrap.dedent(
    """\
    taskvet: 1
    name: tiny
    period: 0.1
    parameters:
      T: 0.5
    inputs:
      x: {type: real, min: 0, max: 1}
      mode: {type: enum, values: [a, b]}
    timers:
      high: {while: x > T}
    outputs:
      speed: {type: real, min: 0, max: 1}
    states:
      Idle:
        initial: true
        outputs: {speed: 0}
      Run:
        outputs: {speed: x}
      Stop:
        outputs: {speed: 0}
    on_invalid: Stop
    transitions:
      - {from: Idle, to: Run, when: x > T and mode == a}
      - {from: any, except: [Stop], to: Stop, when: high > 1.0}
    """
)


def problems(text: str) -> list[str]:
    with pytest.raises(SpecError) as info:
        loads(text, "spec.yaml")
    return [str(p) for p in info.value.problems]


def test_good_spec_loads() -> None:
    spec = loads(GOOD, "spec.yaml")
    assert spec.state_names == ("Idle", "Run", "Stop")
    assert spec.transitions[1].sources == ("Idle", "Run")


def test_guard_errors_are_located_at_the_token() -> None:
    text = GOOD.replace("when: x > T and mode == a", "when: x > T and mdoe == a")
    (msg,) = problems(text)
    line = text.splitlines().index("  - {from: Idle, to: Run, when: x > T and mdoe == a}") + 1
    col = text.splitlines()[line - 1].index("mdoe") + 1
    assert msg.startswith(f"spec.yaml:{line}:{col}: ")
    assert "unknown name 'mdoe'" in msg and "did you mean 'mode'" in msg
    assert msg.endswith("@ $.transitions[0].when")


def test_all_problems_reported_at_once() -> None:
    text = (
        GOOD.replace("to: Run,", "to: Runn,")
        .replace("high > 1.0", "high > 1.0 +")
        .replace("on_invalid: Stop", "on_invalid: Stopp")
        .replace("period: 0.1", "period: fast")
    )
    msgs = problems(text)
    assert len(msgs) == 4, msgs
    joined = "\n".join(msgs)
    assert "unknown target state 'Runn'; did you mean 'Run'?" in joined
    assert "@ $.transitions[1].when" in joined
    assert "on_invalid names unknown state 'Stopp'" in joined
    assert "period must be a number" in joined and "'fast'" in joined
    lines = [int(m.split(":")[1]) for m in msgs]
    assert lines == sorted(lines), "problems come in source order"


@pytest.mark.parametrize(
    ("change", "expected", "path"),
    [
        (("taskvet: 1", "taskvet: 2"), "unsupported format version 2", "$.taskvet"),
        (("taskvet: 1\n", ""), "missing key 'taskvet'", "$"),
        (("    initial: true\n", ""), "no initial state", "$.states"),
        (
            ("    outputs: {speed: x}", "    initial: true\n    outputs: {speed: 0}"),
            "more than one initial state",
            "$.states.Run.initial",
        ),
        (("when: x > T and mode == a", "when: x + 1"), "expected a boolean, got a number", None),
        (("when: x > T and mode == a", "when: mode > a"), "'>' does not order enum values", None),
        (("when: x > T and mode == a", "when: mode == c"), "'c' is not a value of mode", None),
        (("when: x > T and mode == a", "when: x > T &&"), "unexpected character '&'", None),
        (("when: x > T and mode == a", "when: x / 0 > 1"), "division by zero", None),
        (("speed: x}", "speed: mode}"), "expected a number, got an enum (mode)", None),
        (("values: [a, b]", "values: [a, a]"), "duplicate value 'a'", None),
        (("values: [a, b]", "values: [a, yes]"), "read 'yes' as a boolean; quote it", None),
        (("min: 0, max: 1}", "min: 1, max: 0}"), "max 0.0 is below min 1.0", None),
        (("type: enum", "type: string"), "unknown type the string 'string'", None),
        (("while: x > T}", "whilst: x > T}"), "unknown key 'whilst'", None),
        (("except: [Stop]", "except: [Stp]"), "except names unknown state 'Stp'", None),
        (("    outputs: {speed: x}", "    outputs: {}"), "gives no value to output speed", None),
        (("speed: x}", "speed: hold}"), None, None),  # hold is fine outside the initial state
        (
            ("    outputs: {speed: 0}\n  Run", "    outputs: {speed: hold}\n  Run"),
            "initial state Idle must give output speed a constant",
            None,
        ),
        (
            ("  Stop:\n    outputs: {speed: 0}", "  Stop:\n    outputs: {speed: x}"),
            "the on_invalid state Stop must give output speed a constant or hold",
            None,
        ),
        (("parameters:\n  T: 0.5", "parameters:\n  x: 0.5"), "same name as the parameter", None),
        (("name: tiny\n", "name: tiny\nname: again\n"), "duplicate key 'name'", None),
        (("name: tiny", "nmae: tiny"), "unknown key 'nmae' in the spec; did you mean 'name'", None),
        (("- {from: Idle,", "- {from: [Idle, Idle],"), "names state 'Idle' twice", None),
        (("high > 1.0}", "high > 1.0, reset: [hi]}"), "reset names unknown timer", None),
        (("when: high > 1.0", "when: high > 1.0, frm: x"), "unknown key 'frm'", None),
    ],
)
def test_each_problem_is_caught(
    change: tuple[str, str], expected: str | None, path: str | None
) -> None:
    old, new = change
    assert old in GOOD, old
    text = GOOD.replace(old, new, 1)
    if expected is None:
        loads(text, "spec.yaml")
        return
    msgs = problems(text)
    assert any(expected in m for m in msgs), msgs
    for m in msgs:
        file, line, col, rest = m.split(":", 3)
        assert file == "spec.yaml" and int(line) >= 1 and int(col) >= 1 and " @ $" in rest
    if path is not None:
        assert any(m.endswith(f"@ {path}") for m in msgs if expected in m), msgs


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("", "the file is empty"),
        ("- a\n- b\n", "a spec must be a mapping, got a list"),
        ("taskvet: 1\nname: [unclosed\n", "YAML syntax error"),
        ("a: 1\n---\nb: 2\n", "more than one YAML document"),
        ("!!python/object:os.system {}\n", "unsupported YAML tag"),
        ("taskvet: !!python/name:os.system 1\n", "could not determine a constructor"),
    ],
)
def test_not_a_spec(text: str, expected: str) -> None:
    msgs = problems(text)
    assert any(expected in m for m in msgs), msgs


def test_yaml_syntax_error_has_position() -> None:
    (msg,) = problems("taskvet: 1\nname: tiny\nperiod: [0.1\nstates: {}\n")
    file, line, col, _ = msg.split(":", 3)
    assert file == "spec.yaml" and int(line) >= 3 and int(col) >= 1


def test_set_overrides_parameters() -> None:
    spec = loads(GOOD, "spec.yaml", overrides={"T": "0.7"})
    assert float(spec.parameters["T"].value) == 0.7
    msgs = problems_with(GOOD, {"Tx": "0.7"})
    assert any("--set Tx=0.7 names no parameter; did you mean 'T'?" in m for m in msgs)
    msgs = problems_with(GOOD, {"T": "high"})
    assert len(msgs) == 1  # no cascade: expressions naming T are not reported too
    assert "--set T=high: the value must be a decimal number" in msgs[0]


def problems_with(text: str, overrides: dict[str, str]) -> list[str]:
    with pytest.raises(SpecError) as info:
        loads(text, "spec.yaml", overrides=overrides)
    return [str(p) for p in info.value.problems]


def test_reserved_sections_are_kept() -> None:
    text = (
        GOOD
        + "properties:\n  - {name: p, invariant: speed <= 1}\n"
        + "hazards: {H1: {description: d, harm: h, severity: minor}}\n"
    )
    spec = loads(text, "spec.yaml")
    assert spec.properties == ({"name": "p", "invariant": "speed <= 1"},)
    assert spec.hazards["H1"].severity == "minor"
    node = spec.source.node("$.properties[0].invariant")
    assert (
        node is not None
        and node.line == text.splitlines().index("  - {name: p, invariant: speed <= 1}") + 1
    )
