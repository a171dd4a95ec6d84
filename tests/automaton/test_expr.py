"""The expression parser: precedence, chained comparisons, errors with columns."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from automaton.expr import BoolOp, Compare, ExprError, In, Name, Not, parse, unparse


def test_precedence_and_chaining() -> None:
    tree = parse("not a or b and c")
    assert isinstance(tree, BoolOp) and tree.op == "or"
    assert isinstance(tree.operands[0], Not)
    chain = parse("T_l < alpha <= T_h")
    assert isinstance(chain, Compare) and chain.ops == ("<", "<=")
    assert [n.id for n in chain.operands if isinstance(n, Name)] == ["T_l", "alpha", "T_h"]
    member = parse("user in [A01, A02]")
    assert isinstance(member, In) and len(member.options) == 2
    assert unparse(parse("1 - (2 - 3)")) == "1 - (2 - 3)"
    assert unparse(parse("(1 - 2) - 3")) == "1 - 2 - 3"
    assert unparse(parse("-(a + b) * 2")) == "-(a + b) * 2"


@pytest.mark.parametrize(
    ("text", "message", "offset"),
    [
        ("", "empty expression", 0),
        ("alpha >", "expected a value, found the end of the expression", 7),
        ("alpha >> 1", "expected a value, found '>'", 7),
        ("a && b", "unexpected character '&' (use 'and', 'or', 'not' for logic)", 2),
        ("(a or b", "expected ')', found the end of the expression", 7),
        ("a b", "unexpected 'b' after a complete expression", 2),
        ("x in A", "expected '[', found 'A'", 5),
        ("f(", "expected a value, found the end of the expression", 2),
        ("a = 1", "unexpected character '=' (use '==' to compare)", 2),
    ],
)
def test_syntax_errors_have_columns(text: str, message: str, offset: int) -> None:
    with pytest.raises(ExprError) as info:
        parse(text)
    assert info.value.message == message
    assert info.value.offset == offset


NAMES = st.sampled_from(["a", "b", "alpha", "T_h", "band"])
NUMS = st.sampled_from(["0", "1", "0.5", "2.25", "10"])


def exprs(depth: int = 3) -> st.SearchStrategy[str]:
    num: st.SearchStrategy[str] = st.one_of(NAMES, NUMS)
    for _ in range(depth):
        num = st.one_of(
            num,
            st.tuples(num, st.sampled_from(["+", "-", "*", "/"]), num).map(
                lambda t: f"({t[0]} {t[1]} {t[2]})"
            ),
            num.map(lambda e: f"-{e}"),
        )
    cmp = st.tuples(num, st.sampled_from(["<", "<=", "==", "!=", ">", ">="]), num).map(
        lambda t: f"{t[0]} {t[1]} {t[2]}"
    )
    boolean: st.SearchStrategy[str] = st.one_of(cmp, NAMES)
    for _ in range(depth):
        boolean = st.one_of(
            boolean,
            st.tuples(boolean, st.sampled_from(["and", "or", "->"]), boolean).map(
                lambda t: f"({t[0]} {t[1]} {t[2]})"
            ),
            boolean.map(lambda e: f"not ({e})"),
        )
    return boolean


@given(exprs())
def test_unparse_round_trips(text: str) -> None:
    tree = parse(text)
    again = parse(unparse(tree))
    assert unparse(again) == unparse(tree)
    assert _strip(again) == _strip(tree)


def _strip(node: object) -> object:
    """The tree without offsets, for comparing structure."""
    if isinstance(node, tuple):
        return tuple(_strip(n) for n in node)
    if hasattr(node, "__dataclass_fields__"):
        fields = node.__dataclass_fields__  # type: ignore[attr-defined]
        parts = [_strip(getattr(node, f)) for f in fields if f != "offset"]
        return (type(node).__name__, *parts)
    return node
