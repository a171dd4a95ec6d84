"""LTL with past: the parser, and the model checker against an independent evaluator on lassos."""

from __future__ import annotations

import itertools
import random
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from automaton import compile, expr, load
from tests.paths import SPEC
from tests.specgen import specs
from verify.check.abstraction import Abstraction, build
from verify.check.evaluator import Evaluator
from verify.check.lasso import lasso
from verify.logic.ltl import FALSE, TRUE, Atom, Binary, Formula, Unary, parse_ltl

BUNDLED = load(SPEC)


def test_operators_and_state_names() -> None:
    f = parse_ltl("G (state == G -> F state == R)", BUNDLED)
    assert isinstance(f, Unary) and f.op == "G"
    inner = parse_ltl("state == G U state == R", BUNDLED)
    assert isinstance(inner, Binary) and inner.op == "U"
    assert isinstance(inner.left, Atom) and inner.left.text == "state == G"
    past = parse_ltl("H (state != End) S Y alpha > T_h", BUNDLED)
    assert isinstance(past, Binary) and past.op == "S"
    arith = parse_ltl("G ((alpha + 0.1) * 2 > T_h)", BUNDLED)
    assert isinstance(arith, Unary) and isinstance(arith.arg, Atom)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("G (alpah > 0)", "unknown name 'alpah'"),
        ("Y F state == End", "past operators (Y O H S) may contain only atoms"),
        ("G", "expected a value"),
        ("state == End U", "expected a value"),
        ("G (speed)", "expected a boolean"),
    ],
)
def test_bad_formulas(text: str, message: str) -> None:
    with pytest.raises(expr.ExprError) as info:
        parse_ltl(text, BUNDLED)
    assert message in info.value.message


# ---------------------------------------------------------------- an independent evaluator


def evaluate(f: Formula, word: list[dict[Atom, bool]], loop: int) -> bool:
    """f at position 0 of the infinite word word[:loop] (word[loop:])^omega."""
    past_ops = _count_past(f)
    # Unroll the loop so that past values settle; the last copy loops onto itself.
    reps = past_ops + 2
    unrolled = word[:loop] + word[loop:] * reps
    start_last = loop + (reps - 1) * (len(word) - loop)
    n = len(unrolled)

    def succ(i: int) -> int:
        return i + 1 if i + 1 < n else start_last

    def val(g: Formula) -> list[bool]:
        if isinstance(g, Atom):
            if g == TRUE:
                return [True] * n
            if g == FALSE:
                return [False] * n
            return [pos[g] for pos in unrolled]
        if isinstance(g, Unary):
            v = val(g.arg)
            if g.op == "not":
                return [not x for x in v]
            if g.op == "X":
                return [v[succ(i)] for i in range(n)]
            if g.op == "Y":
                return [False, *v[:-1]]
            if g.op == "O":
                out, acc = [], False
                for x in v:
                    acc = acc or x
                    out.append(acc)
                return out
            if g.op == "H":
                out, acc = [], True
                for x in v:
                    acc = acc and x
                    out.append(acc)
                return out
            if g.op == "G":
                return val(Binary("R", FALSE, g.arg))
            if g.op == "F":
                return val(Binary("U", TRUE, g.arg))
        assert isinstance(g, Binary)
        a, b = val(g.left), val(g.right)
        if g.op == "and":
            return [x and y for x, y in zip(a, b, strict=True)]
        if g.op == "or":
            return [x or y for x, y in zip(a, b, strict=True)]
        if g.op == "->":
            return [(not x) or y for x, y in zip(a, b, strict=True)]
        if g.op == "S":
            out, acc = [], False
            for x, y in zip(a, b, strict=True):
                acc = y or (x and acc)
                out.append(acc)
            return out
        if g.op == "W":
            return val(Binary("R", g.right, Binary("or", g.left, g.right)))
        least = g.op == "U"
        v = [not least] * n
        for _ in range(n + 1):
            if least:
                v = [b[i] or (a[i] and v[succ(i)]) for i in range(n)]
            else:
                v = [b[i] and (a[i] or v[succ(i)]) for i in range(n)]
        return v

    return val(f)[0]


def _count_past(f: Formula) -> int:
    if isinstance(f, Atom):
        return 0
    if isinstance(f, Unary):
        return (f.op in "YOH") + _count_past(f.arg)
    return (f.op == "S") + _count_past(f.left) + _count_past(f.right)


def _atoms_of(f: Formula) -> list[Atom]:
    if isinstance(f, Atom):
        return [] if f in (TRUE, FALSE) else [f]
    if isinstance(f, Unary):
        return _atoms_of(f.arg)
    return _atoms_of(f.left) + _atoms_of(f.right)


def word_of(a: Abstraction, ev: Evaluator, f: Formula, path: list[Any]) -> list[dict[Atom, bool]]:
    fns = {x: ev.part(x.expr) for x in _atoms_of(f)}  # type: ignore[arg-type]
    return [{x: fn(i, e) for x, fn in fns.items()} for i, e in path]


def atom_values(ev: Evaluator) -> Any:
    """An atom_value function for lasso(), memoising each atom's part."""
    cache: dict[Atom, Any] = {}

    def atom_value(x: Atom, i: int) -> list[bool]:
        if x not in cache:
            cache[x] = ev.part(x.expr)  # type: ignore[arg-type]
        return [bool(cache[x](i, e)) for e in ev.a.edges[i]]

    return atom_value


def random_lasso(a: Abstraction, rng: random.Random) -> tuple[list[Any], int]:
    """A random run that returns to a configuration it visited: (path, loop start)."""
    path: list[Any] = []
    seen = {0: 0}
    cfg = 0
    while True:
        edge = rng.choice(a.edges[cfg])
        path.append((cfg, edge))
        cfg = edge.target
        if cfg in seen:
            return path, seen[cfg]
        seen[cfg] = len(path)


# ---------------------------------------------------------------- random formulas

ATOMS = [
    "x <= p",
    "x > 0.5",
    "e == u",
    "flag",
    "state == S0",
    "state == S1",
    "out > 0.5",
    "mode == m0",
]


def formulas(depth: int = 3) -> st.SearchStrategy[str]:
    base: st.SearchStrategy[str] = st.sampled_from(ATOMS)
    past: st.SearchStrategy[str] = base
    for _ in range(2):
        past = st.one_of(
            past,
            st.tuples(st.sampled_from(["Y", "O", "H"]), past).map(lambda t: f"{t[0]} ({t[1]})"),
            st.tuples(past, past).map(lambda t: f"({t[0]}) S ({t[1]})"),
        )
    f: st.SearchStrategy[str] = st.one_of(base, past)
    for _ in range(depth):
        f = st.one_of(
            f,
            st.tuples(st.sampled_from(["G", "F", "X", "not"]), f).map(lambda t: f"{t[0]} ({t[1]})"),
            st.tuples(f, st.sampled_from(["U", "R", "W", "and", "or", "->"]), f).map(
                lambda t: f"({t[0]}) {t[1]} ({t[2]})"
            ),
        )
    return f


@settings(max_examples=200)
@given(specs(abstractable=True), formulas(), st.integers(0, 2**32 - 1))
def test_lassos_agree_with_the_evaluator(spec: Any, text: str, seed: int) -> None:
    formula = parse_ltl(text.replace("state == S1", f"state == {spec.state_names[-1]}"), spec)
    a = build(compile(spec), [type("P", (), {"formula": formula})()])
    ev = Evaluator(a)
    atom_value = atom_values(ev)

    found = lasso(a, formula, atom_value)
    if found is not None:
        path, loop = found
        for (_, e), (j, _) in itertools.pairwise(path):
            assert e.target == j  # a real path of the abstraction
        assert path[-1][1].target == path[loop][0]  # the loop closes
        assert evaluate(formula, word_of(a, ev, formula, path), loop)
    rng = random.Random(seed)
    for _ in range(5):
        path, loop = random_lasso(a, rng)
        if evaluate(formula, word_of(a, ev, formula, path), loop):
            assert found is not None, "a satisfying run exists, the checker found none"


def test_liveness_counterexample_is_a_replayable_lasso(tmp_path: Any) -> None:
    import json
    import subprocess
    import sys
    from pathlib import Path

    from tests.paths import ROOT

    spec_path = tmp_path / "live.yaml"
    spec_path.write_text(
        SPEC.read_text().replace(
            "  - name: end_reachable",
            "  - name: always_back_to_end\n    ltl: G F state == End\n  - name: end_reachable",
        )
    )
    exe = Path(sys.executable).with_name("taskvet")
    res = subprocess.run(
        [str(exe), "check", str(spec_path), "--json", "-", "--cex-dir", str(tmp_path / "cex")],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert res.returncode == 1
    result = next(r for r in json.loads(res.stdout)["results"] if r["name"] == "always_back_to_end")
    assert result["status"] == "fails"
    assert result["assumptions"] == [
        "perception_recovers",
        "surgeon_acknowledges",
        "surgeon_answers",
    ]
    cex = result["counterexample"]
    loop = cex["loop_start"]
    assert isinstance(loop, int) and 0 <= loop < len(cex["steps"])
    assert all(s["state"] != "End" for s in cex["steps"][loop:])  # the loop never ends the task
    replay = subprocess.run(
        [
            str(exe),
            "run",
            str(spec_path),
            str(tmp_path / "cex" / "always_back_to_end.jsonl"),
            "--json",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    states = [json.loads(line)["state"] for line in replay.stdout.splitlines()]
    assert states == [s["state"] for s in cex["steps"]]


@settings(max_examples=80)
@given(
    specs(abstractable=True),
    formulas(2),
    st.sampled_from(ATOMS),
    st.sampled_from(ATOMS),
    st.booleans(),
    st.booleans(),
)
def test_fairness_conditions_agree_with_the_tableau(
    spec: Any, text: str, j: str, p: str, use_j: bool, use_p: bool
) -> None:
    last = spec.state_names[-1]
    formula = parse_ltl(text.replace("state == S1", f"state == {last}"), spec)
    justice = [parse_ltl(j.replace("state == S1", f"state == {last}"), spec)] if use_j else []
    persistence = [parse_ltl(p.replace("state == S1", f"state == {last}"), spec)] if use_p else []
    whole: Formula = formula
    for f in justice:
        whole = Binary("and", whole, Unary("G", Unary("F", f)))
    for f in persistence:
        whole = Binary("and", whole, Unary("F", Unary("G", f)))
    a = build(compile(spec), [type("P", (), {"formula": whole})()])
    ev = Evaluator(a)
    atom_value = atom_values(ev)

    fair = lasso(a, formula, atom_value, justice, persistence)
    tableau = lasso(a, whole, atom_value)
    assert (fair is None) == (tableau is None)
    if fair is not None:
        path, loop = fair
        assert path[-1][1].target == path[loop][0]
        assert evaluate(whole, word_of(a, ev, whole, path), loop)


def test_yesterday_is_false_on_the_first_tick() -> None:
    """Y p is false on the first tick, even when p is H q (which is true before the start)."""
    from automaton import loads
    from verify.check.checker import check

    extra = (
        '  - {name: y_h, ltl: "Y (H true)"}\n'
        '  - {name: x_y_h, ltl: "X (Y (H true))"}\n'
        '  - {name: not_y, ltl: "not Y (state == I)"}\n'
        "  - name: end_reachable"
    )
    report = check(loads(SPEC.read_text().replace("  - name: end_reachable", extra), "y.yaml"))
    status = {r.name: r.status for r in report.results}
    assert status["y_h"] == "fails"
    assert status["x_y_h"] == "holds"
    assert status["not_y"] == "holds"


@settings(max_examples=80, deadline=None)
@given(
    specs(abstractable=True),
    formulas(2),
    st.sampled_from(ATOMS),
    st.sampled_from(ATOMS),
)
def test_response_pairs_over_approximate_the_assumption(
    spec: Any, text: str, p: str, q: str
) -> None:
    """G (p -> F q) as a loop condition admits every run the assumption admits (no lasso
    there means none under the assumption), and its lassos answer p within the loop."""
    last = spec.state_names[-1]
    fix = lambda s: s.replace("state == S1", f"state == {last}")  # noqa: E731
    formula = parse_ltl(fix(text), spec)
    left, right = parse_ltl(fix(p), spec), parse_ltl(fix(q), spec)
    assumption = Unary("G", Binary("->", left, Unary("F", right)))
    whole: Formula = Binary("and", formula, assumption)
    a = build(compile(spec), [type("P", (), {"formula": whole})()])
    ev = Evaluator(a)
    atom_value = atom_values(ev)
    loose = lasso(a, formula, atom_value, responses=[(left, right)])
    exact = lasso(a, whole, atom_value)
    if loose is None:
        assert exact is None
    else:
        path, loop = loose
        assert path[-1][1].target == path[loop][0]
        assert evaluate(formula, word_of(a, ev, formula, path), loop)
        cycle = word_of(a, ev, Binary("and", left, right), path[loop:])
        values = [evaluate(left, [w], 0) for w in cycle], [evaluate(right, [w], 0) for w in cycle]
        assert any(values[1]) or not any(values[0])


@pytest.mark.parametrize(
    "text",
    [
        "Y state == I and state == GTR -> Y (alpha >= T_h and action == A04)",
        "state == ERR -> O (alpha <= T_l) or not H (state != UI)",
        "(state == I S alpha > T_h) or Y Y (state == G -> false)",
        "true and (H (alpha < T_l -> state == ERR) -> Y O (state == R))",
    ],
)
def test_a_compiled_past_formula_agrees_with_its_walk(text: str) -> None:
    from verify.logic.ltl import atoms
    from verify.logic.past import PastMonitor

    f = parse_ltl(text, BUNDLED)
    past = PastMonitor([f])
    leaves = sorted({a.text for a in atoms(f)})
    value = past.compiled(f, lambda atom: lambda truths: truths[atom.text])
    update = past.compiled_update(lambda atom: lambda truths: truths[atom.text])
    for bits in itertools.product((False, True), repeat=len(leaves)):
        truths = dict(zip(leaves, bits, strict=True))
        truths.update(true=True, false=False)
        for memory in itertools.product((False, True), repeat=len(past.stored)):

            def look(atom: Atom, truths: dict[str, bool] = truths) -> bool:
                return truths[atom.text]

            assert value(truths, memory) == past.value(f, look, memory)
            assert update(truths, memory) == past.update(look, memory)
