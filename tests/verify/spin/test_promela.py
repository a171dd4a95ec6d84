"""SPIN cross-checks ``taskvet check`` on the Promela export: same verdicts, no longer traces.

Every test runs the real tool chain (``spin -a``, ``gcc``, ``pan``, ``spin -t``) through
:func:`verify.spin.spin_verdicts`: depth-first for the verdict, breadth-first for the
shortest trail, whose length in ticks is counted in SPIN's own replay.
"""

from __future__ import annotations

import dataclasses
import math
import re
import shutil
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from automaton import Spec, UnsupportedSpecError, load, loads
from tests.paths import SPEC
from tests.specgen import specs
from verify.check.checker import Result, check
from verify.cli import entry
from verify.logic.properties import Property, parse_assumptions, parse_properties
from verify.spin import SpinVerdict, block_names, exported, spin_verdicts, to_promela

CFLAGS = ("-O0",)  # the models are small: compile fast


def test_spin_is_installed() -> None:
    assert shutil.which("spin") and shutil.which("gcc")


def _results(spec: Spec) -> dict[str, Result]:
    return {r.name: r for r in check(spec).results}


def assert_agree(
    spec: Spec, verdicts: tuple[SpinVerdict, ...], props: list[Property] | None = None
) -> int:
    """Same status for every property; taskvet's trace no longer than SPIN's BFS trail.

    Returns the number of traces compared.
    """
    results = _results(spec)
    compared = 0
    expected = exported(parse_properties(spec), parse_assumptions(spec)) if props is None else props
    assert [v.name for v in verdicts] == [p.name for p in expected]
    for v in verdicts:
        r = results[v.name]
        assert v.status == r.status, (v, r.status, r.message)
        has_trace = (v.kind == "reachable") == (v.status == "holds") and v.status != "vacuous"
        has_trace &= v.kind not in ("leads_to", "ltl")  # lassos: SPIN's are not comparable
        if has_trace:
            assert r.counterexample is not None and v.ticks is not None
            assert len(r.counterexample.steps) <= v.ticks, (v, len(r.counterexample.steps))
            compared += 1
        else:
            assert v.ticks is None
    return compared


def test_bundled_spec_same_verdicts(tmp_path: Path) -> None:
    spec = load(SPEC)
    verdicts = spin_verdicts(spec, tmp_path, cflags=CFLAGS)
    assert all(v.status == "holds" for v in verdicts)
    assert assert_agree(spec, verdicts) == 2  # the witnesses of the two reachable properties
    ticks = {v.name: v.ticks for v in verdicts if v.kind == "reachable"}
    assert ticks["end_reachable"] == 3  # invalid -> ERR, ack -> UI, A08 -> End
    hold = math.ceil(spec.parameters["T_conf"].value / spec.period)  # ticks per held reading
    assert ticks["autonomous_end_reachable"] == 5 * hold  # GTR, G, GTT, R, End: no ERR, no UI


MUTANTS = [
    # alpha == T_l no longer stops: the boundary tick is the counterexample
    (
        "- name: low_confidence\n    from: any\n    to: ERR\n    when: alpha <= T_l",
        "- name: low_confidence\n    from: any\n    to: ERR\n    when: alpha < T_l",
    ),
    # UI one tick early
    ("when: band > M_tol", "when: band >= M_tol"),
    # grasp without at_goal
    ("to: G, when: held >= T_conf and at_goal,", "to: G, when: held >= T_conf,"),
    # End straight from GTT
    ("{name: end, from: R, to: End", "{name: end, from: [R, GTT], to: End"),
]


@pytest.mark.parametrize("mutant", range(len(MUTANTS)))
def test_broken_bundled_spec_same_counterexamples(tmp_path: Path, mutant: int) -> None:
    old, new = MUTANTS[mutant]
    text = SPEC.read_text()
    assert old in text
    spec = loads(text.replace(old, new), "mutant.yaml")
    results = _results(spec)
    # The properties the mutant breaks, and the witness: SPIN runs those.
    props = [
        p
        for p in exported(parse_properties(spec), parse_assumptions(spec))
        if results[p.name].status != "holds" or p.kind == "reachable"
    ]
    assert len(props) >= 2
    verdicts = spin_verdicts(spec, tmp_path, props, cflags=CFLAGS)
    assert assert_agree(spec, verdicts, props) == len(props)


ATOMS = [
    "x <= p",
    "x > q",
    "x == p",
    "x >= 0.5",
    "y > p",
    "e == u",
    "e in [v, w]",
    "flag",
    "state == S0",
    "state == S1",
    "state != S2",
    "mode == m1",
    "out > 0.5",
    "out == 0",
    "out <= q",
    "prev(state) == S1",
    "prev(mode) == m0",
    "state == prev(state)",
    "mode != prev(mode)",
]
TIMER_ATOMS = ["{t} > r", "{t} >= 0.3", "{t} == 0", "prev({t}) < 0.5"]
LTL_SHAPES = [
    "G ({a})",
    "G (({a}) -> F ({b}))",
    "F G ({a})",
    "G F ({a})",
    "({a}) U ({b})",
    "({a}) R ({b})",
    "({a}) W ({b})",
    "F (({a}) and G ({b}))",
]
WEAK_UNTIL_SHAPES = [
    "({a}) W ({b})",
    "G (({c}) -> (({a}) W ({b})))",
    "(({a}) W ({b})) and F ({c})",
    "G F ({c}) -> (({a}) W ({b}))",
    "not (({a}) W ({b}))",
]


@st.composite
def formulas(draw: st.DrawFn, spec: Spec, depth: int = 2) -> str:
    atoms = [a for a in ATOMS if "S2" not in a or "S2" in spec.states]
    for t in spec.timers:
        atoms += [a.format(t=t) for a in TIMER_ATOMS]
    if depth == 0 or draw(st.booleans()):
        return draw(st.sampled_from(atoms))
    op = draw(st.sampled_from(["and", "or", "->", "not"]))
    if op == "not":
        return f"not ({draw(formulas(spec, depth - 1))})"
    return f"({draw(formulas(spec, depth - 1))}) {op} ({draw(formulas(spec, depth - 1))})"


@st.composite
def specs_with_properties(draw: st.DrawFn, weak_until: bool = False) -> Spec:
    """A generated spec with 2 to 5 properties; with ``weak_until`` every one an LTL formula
    with a ``W`` (nested in a G, an implication, a conjunction)."""
    spec = draw(specs(abstractable=True))
    props: list[dict[str, Any]] = []
    for k in range(draw(st.integers(2, 5))):
        if weak_until:
            a, b, c = (draw(formulas(spec, 1)) for _ in range(3))
            shape = draw(st.sampled_from(WEAK_UNTIL_SHAPES))
            props.append({"name": f"p{k}-ltl", "ltl": shape.format(a=a, b=b, c=c)})
            continue
        kinds = ["invariant", "reachable", "response", "precedence", "leads_to", "ltl"]
        kind = draw(st.sampled_from(kinds))
        body: Any
        if kind in ("invariant", "reachable"):
            body = draw(formulas(spec))
        elif kind == "leads_to":
            body = {"if": draw(formulas(spec, 1)), "then": draw(formulas(spec, 1))}
        elif kind == "ltl":
            shape = draw(st.sampled_from(LTL_SHAPES))
            body = shape.format(a=draw(formulas(spec, 1)), b=draw(formulas(spec, 1)))
        elif kind == "response":
            body = {
                "if": draw(formulas(spec, 1)),
                "then": draw(formulas(spec, 1)),
                "within": f"{draw(st.integers(0, 3))} ticks",
            }
        else:
            body = {"before": draw(formulas(spec, 1)), "then": draw(formulas(spec, 1))}
        props.append({"name": f"p{k}-{kind}", kind: body})
    return dataclasses.replace(spec, properties=tuple(props))


@settings(
    max_examples=10,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(spec=specs_with_properties())
def test_generated_specs_same_verdicts(
    tmp_path_factory: pytest.TempPathFactory, spec: Spec
) -> None:
    try:
        expected = check(spec)
    except UnsupportedSpecError:
        with pytest.raises(UnsupportedSpecError):
            to_promela(spec)
        return
    assert expected is not None
    verdicts = spin_verdicts(spec, tmp_path_factory.mktemp("spin"), cflags=CFLAGS)
    assert_agree(spec, verdicts)
    # The readable variant (ltl formulas over the tick's variables) agrees as well.
    exposed = spin_verdicts(spec, tmp_path_factory.mktemp("spin"), cflags=CFLAGS, expose=True)
    assert exposed == verdicts


@settings(
    max_examples=6,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(spec=specs_with_properties(weak_until=True))
def test_generated_weak_until_same_verdicts(
    tmp_path_factory: pytest.TempPathFactory, spec: Spec
) -> None:
    try:
        check(spec)
    except UnsupportedSpecError:
        return
    verdicts = spin_verdicts(spec, tmp_path_factory.mktemp("spin"), cflags=CFLAGS)
    assert len(verdicts) == len(spec.properties)
    assert_agree(spec, verdicts)


def test_block_names_per_property() -> None:
    spec = load(SPEC)
    props = exported(parse_properties(spec), parse_assumptions(spec))
    names = block_names(props, parse_assumptions(spec))
    text = to_promela(spec)
    for p in props:
        assert len(names[p.name]) == (2 if p.kind in ("response", "precedence") else 1)
        for block in names[p.name]:
            assert f"ltl {block} {{" in text


def test_export_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pp.pml"
    assert entry(["export", "promela", str(SPEC), "-o", str(out), "--set", "T_h=0.7"]) == 0
    assert "ltl end_reachable {" in out.read_text()
    assert entry(["export", "promela", str(SPEC)]) == 0
    assert capsys.readouterr().out == to_promela(load(SPEC))
    assert entry(["export", "promela", str(tmp_path / "missing.yaml")]) == 2


# Weak-until properties of the bundled spec (its assumptions dropped, so the export states
# them): ERR is left only on an acknowledgement (holds); I is left only on a held reading
# (fails: a low-confidence reading sends I to ERR); End is never entered before R (fails:
# the surgeon's A08 in UI); from UI, End only after the surgeon's A08 or an error (fails:
# the surgeon's A07 leads to R, whose reading A08 ends the task); GTT never before the
# gripper closes (holds), inside an implication.
WEAK_UNTIL = [
    "G (state == ERR -> (state == ERR W user == ack))",
    "state == I W held > 0",
    "state != End W state == R",
    "G (state == UI -> (state != End W (user == A08 or state == ERR)))",
    "G F state == I -> (state != GTT W gripper == closed)",
]


def _weak_until_spec() -> Spec:
    spec = load(SPEC)
    props = [{"name": f"w{k}", "ltl": text} for k, text in enumerate(WEAK_UNTIL)]
    return dataclasses.replace(spec, properties=tuple(props), assumptions=())


def test_weak_until_is_written_as_its_dual() -> None:
    spec = _weak_until_spec()
    text = to_promela(spec)
    claims = [line for line in text.splitlines() if line.startswith("ltl w")]
    assert len(claims) == len(WEAK_UNTIL)
    for line in claims:
        assert " W " not in line and "|| [](" not in line
    # p W q is !((!q) U (!p && !q)): with p and q the bits of the atoms of w1.
    w1 = next(line for line in claims if line.startswith("ltl w1 "))
    m = re.search(r"!\(\(!\((\w+)\)\) U \(!\((\w+)\) && !\(\1\)\)\)", w1)
    assert m is not None, w1
    assert m.group(1) != m.group(2)


def test_weak_until_same_verdicts_on_bundled_spec(tmp_path: Path) -> None:
    spec = _weak_until_spec()
    verdicts = spin_verdicts(spec, tmp_path, cflags=CFLAGS)
    assert [v.status for v in verdicts] == ["holds", "fails", "fails", "fails", "holds"]
    assert_agree(spec, verdicts)
