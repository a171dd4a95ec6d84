"""Properties of every kind under the assumptions they name: judged on the runs that satisfy
them (a violating prefix counts only if it extends to such a run), with lassos that replay."""

from __future__ import annotations

import dataclasses
import json
import textwrap
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from automaton import Spec, SpecError, compile, loads
from tests.specgen import specs
from verify.check.checker import Counterexample, Result, check
from verify.cli import entry
from verify.fuzz.monitor import monitorable
from verify.logic.properties import parse_assumptions, parse_properties
from verify.spin import exported, to_promela

# A machine with a fault sink: once broken, it stays in Fault. Under 'no_fault' the
# invariant and the bounded response hold; on every run they do not.
FAULT = textwrap.dedent(
    """\
    taskvet: 1
    name: fault_sink
    period: 1
    inputs:
      req: {type: bool}
      broken: {type: bool, default: false}
    outputs:
      busy: {type: bool}
    states:
      Idle: {initial: true, outputs: {busy: false}}
      Work: {outputs: {busy: true}}
      Done: {outputs: {busy: false}}
      Fault: {outputs: {busy: false}}
    on_invalid: Fault
    transitions:
      - {from: any, to: Fault, when: broken}
      - {from: Idle, to: Work, when: req}
      - {from: Work, to: Done, when: true}
      - {from: Done, to: Idle, when: true}
    assumptions:
      - {name: no_fault, ltl: G not state == Fault}
      - {name: requests, ltl: G F req}
      - {name: quiet, ltl: G not req}
    properties:
      - {name: never_fault, invariant: state != Fault, assumptions: [no_fault]}
      - {name: never_fault_on_every_run, invariant: state != Fault}
      - name: work_is_done
        response: {if: state == Work, then: state == Done, within: 1 ticks}
        assumptions: [no_fault]
      - name: work_is_done_on_every_run
        response: {if: state == Work, then: state == Done, within: 1 ticks}
      - name: done_after_work
        precedence: {before: state == Work, then: state == Done}
        assumptions: [no_fault]
      - name: rest_after_work
        precedence: {before: state == Work, then: "state in [Done, Fault]"}
        assumptions: [no_fault]
      - name: rest_after_work_on_every_run
        precedence: {before: state == Work, then: "state in [Done, Fault]"}
      - {name: done_reachable, reachable: state == Done, assumptions: [no_fault, requests]}
      - {name: done_reachable_quietly, reachable: state == Done, assumptions: [quiet]}
      - name: work_never_starts_quietly
        response: {if: state == Work, then: state == Done, within: 1 ticks}
        assumptions: [quiet]
      - {name: contradiction, invariant: state != Work, assumptions: [requests, quiet]}
      - {name: idle_forever, invariant: state != Work, assumptions: [no_fault]}
      - {name: requests_answered, leads_to: {if: req, then: state == Done}, assumptions: [no_fault]}
      - {name: safety_twice_listed, invariant: busy -> state == Work, assumptions: []}
    """
)

EXPECTED = {
    "never_fault": ("holds", ""),
    "never_fault_on_every_run": ("fails", "violated at tick 0"),
    "work_is_done": ("holds", ""),
    "work_is_done_on_every_run": ("fails", "'then' did not hold within 1 ticks of 'if'"),
    "done_after_work": ("holds", ""),
    "rest_after_work": ("holds", ""),
    "rest_after_work_on_every_run": ("fails", "'then' held before 'before' ever did"),
    "done_reachable": (
        "holds",
        "witness of 2 ticks, on a run that satisfies its assumptions (it loops from tick 3)",
    ),
    "done_reachable_quietly": ("fails", "no run that satisfies its assumptions reaches it"),
    "work_never_starts_quietly": (
        "vacuous",
        "its 'if' never holds on a run that satisfies its assumptions",
    ),
    "contradiction": ("vacuous", "no run satisfies its assumptions (requests, quiet)"),
    "idle_forever": (
        "fails",
        "violated at tick 0, on a run that satisfies its assumptions (it loops from tick 2)",
    ),
    "requests_answered": ("fails", "a run that loops from tick 4 violates it"),
    "safety_twice_listed": ("holds", ""),
}


def _results(spec: Spec) -> dict[str, Result]:
    return {r.name: r for r in check(spec).results if r.kind != "builtin"}


def _loop_repeats(spec: Spec, cex: Counterexample) -> list[str]:
    """The states of the counterexample with its loop run twice more; asserts that the loop's
    states and outputs come back each time (a lasso of the supervisor)."""
    assert cex.loop_start is not None
    period = float(spec.period)
    loop = list(cex.samples[cex.loop_start :])
    samples = [*cex.samples, *loop, *loop]
    replay = compile(spec).run([{**s, "t": period * (k + 1)} for k, s in enumerate(samples)])
    seen = [(t.state, t.outputs) for t in replay]
    n, width = len(cex.samples), len(loop)
    assert seen[cex.loop_start : n] == seen[n : n + width] == seen[n + width :]
    assert [t.state for t in replay[:n]] == [s["state"] for s in cex.steps]
    return [t.state for t in replay]


def test_every_kind_under_named_assumptions() -> None:
    spec = loads(FAULT, "fault.yaml")
    got = _results(spec)
    assert {n: (r.status, r.message) for n, r in got.items()} == EXPECTED
    assert got["never_fault"].assumptions == ("no_fault",)
    assert got["done_reachable"].assumptions == ("no_fault", "requests")
    assert got["never_fault_on_every_run"].assumptions == ()
    assert got["safety_twice_listed"].assumptions == ()
    # The witness and the counterexample are lassos that satisfy the assumptions.
    witness = got["done_reachable"].counterexample
    assert witness is not None
    states = _loop_repeats(spec, witness)
    assert "Done" in states[:2] and "Fault" not in states
    loop = witness.samples[witness.loop_start :]
    assert any(s["req"] for s in loop)  # G F req
    cex = got["idle_forever"].counterexample
    assert cex is not None and cex.steps[0]["state"] == "Work"
    assert "Fault" not in _loop_repeats(spec, cex)


def test_the_json_lists_each_verdicts_assumptions(tmp_path: Any) -> None:
    path = tmp_path / "fault.yaml"
    path.write_text(FAULT)
    out = tmp_path / "check.json"
    assert entry(["check", str(path), "--json", str(out), "--cex-dir", str(tmp_path)]) == 1
    data = {r["name"]: r for r in json.loads(out.read_text())["results"]}
    assert data["never_fault"]["assumptions"] == ["no_fault"]
    assert data["never_fault_on_every_run"]["assumptions"] == []
    assert data["idle_forever"]["counterexample"]["loop_start"] == 2
    # The counterexample file replays to the same states.
    trace = tmp_path / "idle_forever.jsonl"
    assert entry(["run", str(path), str(trace), "--json"]) == 0


@pytest.mark.parametrize(
    ("listing", "message", "at"),
    [
        ("[no_falt]", "property p names unknown assumption 'no_falt'; did you mean 'no_fault'? "
         "(assumptions: no_fault, requests, quiet)", "no_falt"),
        ("no_fault", "property p: assumptions must be a list of assumption names "
         "(e.g. 'assumptions: [no_fault]')", "no_fault"),
        ("[no_fault, no_fault]", "property p names assumption 'no_fault' twice", ", no_fault"),
        ("[A1]", "property p names unknown assumption 'A1' "
         "(assumptions: no_fault, requests, quiet)", "A1"),
    ],
)
def test_unknown_assumptions_are_spec_errors_where_written(
    listing: str, message: str, at: str
) -> None:
    line = f"  - {{name: p, invariant: state != Fault, assumptions: {listing}}}"
    text = FAULT.split("properties:\n")[0] + "properties:\n" + line + "\n"
    with pytest.raises(SpecError) as info:
        parse_properties(loads(text, "fault.yaml"))
    (problem,) = info.value.problems
    column = line.rindex(at) + 1 + (2 if at.startswith(", ") else 0)
    assert str(problem).startswith(f"fault.yaml:{len(text.splitlines())}:{column}: {message} @")


def test_unnamed_assumptions_are_named_by_place() -> None:
    text = FAULT.replace("  - {name: quiet, ltl: G not req}", "  - G not req")
    text = text.replace("assumptions: [requests, quiet]", "assumptions: [requests, A3]")
    text = text.replace("assumptions: [quiet]", "assumptions: [A3]")
    got = _results(loads(text, "fault.yaml"))
    assert got["contradiction"].message == "no run satisfies its assumptions (requests, A3)"
    assert got["done_reachable_quietly"].status == "fails"


def test_named_assumptions_are_neither_fuzzed_nor_exported() -> None:
    spec = loads(FAULT, "fault.yaml")
    props = {p.name: p for p in parse_properties(spec)}
    assert not monitorable(props["never_fault"])
    assert monitorable(props["never_fault_on_every_run"])
    assert monitorable(props["safety_twice_listed"])  # assumptions: [] is none
    names = [p.name for p in exported(parse_properties(spec), parse_assumptions(spec))]
    assert names == ["never_fault_on_every_run", "work_is_done_on_every_run",
                     "rest_after_work_on_every_run", "safety_twice_listed"]
    assert "never_fault (invariant): not exported" in to_promela(spec)


# ------------------------------------------------------------------ against LTL twins

ASSUMPTION_SHAPES = [
    "G F ({a})",
    "F G ({a})",
    "G not ({a})",
    "G ({a})",
    "G (({a}) -> F ({b}))",
    "F ({a})",
]
ANY_ATOMS = ["x <= p", "x > 0.5", "e == u", "flag", "state == S0", "state == S1", "mode == m1"]
# Invariants read no input: an invariant that does is not required on invalid ticks, where
# its LTL twin would be.
NO_INPUT_ATOMS = ["state == S0", "state == S1", "state != S2", "prev(state) == S1",
                  "mode == m1", "out == 0", "prev(mode) == m0", "state == prev(state)"]


def _twin(kind: str, body: Any) -> tuple[str, bool]:
    """An LTL formula with the property's meaning, and whether its verdict is the opposite
    (a reachability property holds exactly when no run avoids its target)."""
    if kind == "invariant":
        return f"G ({body})", False
    if kind == "response":
        later = " or ".join(["X " * k + f"({body['then']})" for k in range(body["n"] + 1)])
        return f"G (({body['if']}) -> {later})", False
    if kind == "precedence":
        return f"(not ({body['then']})) W (({body['before']}) and not ({body['then']}))", False
    return f"not ((not ({body['avoiding']})) U ({body['target']}))", True


@st.composite
def twins(draw: st.DrawFn) -> tuple[Spec, list[tuple[str, str, str, bool]]]:
    spec = draw(specs(abstractable=True))
    # Few atoms, shared by properties and assumptions, so that assumptions often remove
    # exactly the runs that violate a property (or reach its target).
    pool = [a for a in ANY_ATOMS if "S2" not in a or "S2" in spec.states]
    atoms = draw(st.lists(st.sampled_from(pool), min_size=2, max_size=3, unique=True))
    pool = [a for a in NO_INPUT_ATOMS if "S2" not in a or "S2" in spec.states]
    own = draw(st.lists(st.sampled_from(pool), min_size=2, max_size=2, unique=True))
    assumptions = []
    for k in range(draw(st.integers(1, 2))):
        shape = draw(st.sampled_from(ASSUMPTION_SHAPES))
        a, b = (draw(st.sampled_from(atoms + own)) for _ in range(2))
        assumptions.append({"name": f"a{k}", "ltl": shape.format(a=a, b=b)})
    props: list[dict[str, Any]] = []
    pairs = []
    for k in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["invariant", "response", "precedence", "reachable"]))
        one, two = draw(st.sampled_from(own if kind == "invariant" else atoms)), draw(
            st.sampled_from(atoms)
        )
        named = draw(st.lists(st.sampled_from([a["name"] for a in assumptions]), min_size=1,
                              unique=True))
        if draw(st.booleans()):  # an assumption about the property's own atoms
            shape = draw(st.sampled_from(ASSUMPTION_SHAPES))
            a, b = (draw(st.sampled_from([one, two, f"not ({one})", f"not ({two})"]))
                    for _ in range(2))
            assumptions.append({"name": f"own{k}", "ltl": shape.format(a=a, b=b)})
            named = [*named[:1], f"own{k}"]
        if kind == "invariant":
            body: Any = f"{one} -> {draw(st.sampled_from(own))}"
            raw: Any = body
        elif kind == "response":
            n = draw(st.integers(0, 2))
            body = {"if": one, "then": two, "n": n}
            raw = {"if": one, "then": two, "within": f"{n} ticks"}
        elif kind == "precedence":
            body = raw = {"before": one, "then": two}
        else:
            avoiding = draw(st.sampled_from([*atoms, "false"]))
            body = {"target": one, "avoiding": avoiding}
            raw = {"target": one, "avoiding": avoiding}
        twin, opposite = _twin(kind, body)
        props.append({"name": f"p{k}", kind: raw, "assumptions": named})
        props.append({"name": f"p{k}_twin", "ltl": twin, "assumptions": named})
        pairs.append((f"p{k}", f"p{k}_twin", kind, opposite))
    spec = dataclasses.replace(spec, properties=tuple(props), assumptions=tuple(assumptions))
    return spec, pairs


@settings(
    max_examples=60,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(case=twins())
def test_verdicts_agree_with_their_ltl_twins(
    case: tuple[Spec, list[tuple[str, str, str, bool]]],
) -> None:
    spec, pairs = case
    got = _results(spec)
    for name, twin, kind, opposite in pairs:
        r, t = got[name], got[twin]
        if t.status == "vacuous":  # no run satisfies the assumptions
            assert r.status == "vacuous" and r.message == t.message
            continue
        if r.status == "vacuous":  # its trigger never happens on a run that satisfies them
            assert kind in ("response", "precedence") and t.status == "holds", (r, t)
            continue
        expected = {"holds": "fails", "fails": "holds"}[t.status] if opposite else t.status
        assert r.status == expected, (kind, r, t)
        if r.counterexample is not None:
            _loop_repeats(spec, r.counterexample)


def test_spin_agrees_on_what_the_export_states(tmp_path: Any) -> None:
    """A spec with assumptions: its properties under none are exported, an LTL one naming
    none included, and real SPIN gives their verdicts."""
    from verify.spin import spin_verdicts

    extra = "  - {name: work_ends, ltl: G (state == Work -> F state == Done), assumptions: []}\n"
    spec = loads(FAULT + extra, "fault.yaml")
    verdicts = {v.name: v.status for v in spin_verdicts(spec, tmp_path, cflags=("-O0",))}
    got = _results(spec)
    assert verdicts == {name: got[name].status for name in verdicts}
    assert verdicts["work_ends"] == "fails" and got["work_ends"].assumptions == ()
    assert set(verdicts) == {"never_fault_on_every_run", "work_is_done_on_every_run",
                             "rest_after_work_on_every_run", "safety_twice_listed", "work_ends"}
