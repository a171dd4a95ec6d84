"""The operator's console and what a guard reads in a state, found from the guards."""

from __future__ import annotations

import re
from collections.abc import Mapping

from hypothesis import given
from hypothesis import strategies as st

from automaton import expr as ex
from automaton import load, loads
from automaton.analysis import console, in_state, through_timers, values_compared
from tests.paths import SPEC

ACTIONS = [f"A{k:02d}" for k in range(1, 9)]
STATES = ["I", "GTR", "G", "UI"]


def test_the_bundled_console_from_the_guards() -> None:
    con = console(load(SPEC), "user", ACTIONS)
    assert con is not None
    assert (con.input, con.idle, dict(con.acks), con.asks) == ("user", "none", {"ERR": "ack"},
                                                               ("UI",))


def test_renamed_states_keep_their_console() -> None:
    text = re.sub(r"\bUI\b", "AskSurgeon", re.sub(r"\bERR\b", "Halted", SPEC.read_text()))
    con = console(loads(text, "renamed.yaml"), "user", ACTIONS)
    assert con is not None and dict(con.acks) == {"Halted": "ack"}
    assert con.asks == ("AskSurgeon",)


def test_a_timer_read_in_a_state_compares_only_that_states_action() -> None:
    """The bundled hold timer names every step's action; leaving G it counts only A06."""
    spec = load(SPEC)
    go_to_target = next(t for t in spec.transitions if t.name == "go_to_target")
    anywhere = {v for e in through_timers(spec, go_to_target.when)
                for v in values_compared(e, "action")}
    assert anywhere == {"A04", "A05", "A06", "A07", "A08"}
    in_g = {v for e in through_timers(spec, go_to_target.when, "G")
            for v in values_compared(e, "action")}
    assert in_g == {"A06"}


def test_in_state_folds_the_connectives() -> None:
    cases = {
        "state == G": "true",
        "state != G": "false",
        "state in [I, G] and x": "x",
        "not (state == I) and x": "x",
        "state == I -> x": "true",
        "state == G -> x": "x",
        "x -> state == G": "true",
        "x or state == I": "x",
        "state == I and x or y": "y",
    }
    for text, want in cases.items():
        assert ex.unparse(in_state(ex.parse(text), "G")) == want, text


# A Boolean fragment over state comparisons and two free atoms: in_state(e, S) has the value
# of e wherever the state is S.
_ATOMS = st.sampled_from(["x", "y"]).map(lambda n: ex.Name(n))
_STATE_ATOMS = st.one_of(
    st.builds(lambda s, op: ex.Compare((ex.Name("state"), ex.Name(s)), (op,)),
              st.sampled_from(STATES), st.sampled_from(["==", "!="])),
    st.builds(lambda opts: ex.In(ex.Name("state"), tuple(ex.Name(o) for o in opts)),
              st.lists(st.sampled_from(STATES), min_size=1, max_size=3, unique=True)),
)
_EXPRS = st.recursive(
    st.one_of(_ATOMS, _STATE_ATOMS),
    lambda inner: st.one_of(
        st.builds(ex.Not, inner),
        st.builds(lambda op, xs: ex.BoolOp(op, tuple(xs)), st.sampled_from(["and", "or"]),
                  st.lists(inner, min_size=2, max_size=3)),
        st.builds(ex.Implies, inner, inner),
    ),
    max_leaves=8,
)


def _value(node: ex.Expr, env: Mapping[str, object]) -> bool:
    match node:
        case ex.Literal_(value=v):
            return v
        case ex.Name(id=n):
            return bool(env[n])
        case ex.Not(operand=a):
            return not _value(a, env)
        case ex.BoolOp(op="and", operands=ops):
            return all(_value(o, env) for o in ops)
        case ex.BoolOp(op="or", operands=ops):
            return any(_value(o, env) for o in ops)
        case ex.Implies(left=a, right=b):
            return not _value(a, env) or _value(b, env)
        case ex.Compare(operands=(ex.Name(id="state"), ex.Name(id=s)), ops=(op,)):
            return (env["state"] == s) == (op == "==")
        case ex.In(item=ex.Name(id="state"), options=opts):
            return any(env["state"] == o.id for o in opts if isinstance(o, ex.Name))
    raise AssertionError(node)


@given(_EXPRS, st.sampled_from(STATES), st.booleans(), st.booleans())
def test_in_state_keeps_the_value_in_that_state(
    node: ex.Expr, state: str, x: bool, y: bool
) -> None:
    env = {"state": state, "x": x, "y": y}
    folded = in_state(node, state)
    assert _value(folded, env) == _value(node, env)
    assert not any(isinstance(n, (ex.Compare, ex.In)) for n in ex.walk(folded))


def test_a_misread_move_is_perceptions_and_never_the_operators() -> None:
    con = console(load(SPEC), "user", ("A03", "A04"))
    assert con is not None
    assert con.waiting == {"UI", "ERR"}
    assert con.misread_move("I", "GTR", "A04", "A03")
    assert not con.misread_move("I", "GTR", "A04", "A04")  # read right
    for waiting in ("UI", "ERR"):  # the operator's answer, entering or leaving
        assert not con.misread_move("I", waiting, "A04", "A03")
        assert not con.misread_move(waiting, "GTR", "A04", "A03")
