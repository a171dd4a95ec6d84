"""Expressions of the spec language: a real parser into a small typed AST.

Guards, timer conditions, outputs and properties are written as expressions::

    >>> from automaton.expr import parse
    >>> parse("T_l < alpha < T_h and action in [A04, A05]")
    BoolOp(op='and', operands=(Compare(...), In(...)), offset=0)

Grammar, loosest binding first::

    expr    := implies
    implies := or ('->' implies)?                                   # a -> b: not a or b
    or      := and ('or' and)*
    and     := not ('and' not)*
    not     := 'not' not | compare
    compare := sum (('<' | '<=' | '>' | '>=' | '==' | '!=') sum)*   # chained like Python
             | sum 'in' '[' sum (',' sum)* ']'
    sum     := product (('+' | '-') product)*
    product := unary (('*' | '/') unary)*
    unary   := '-' unary | atom
    atom    := NUMBER | NAME | NAME '(' expr (',' expr)* ')' | 'true' | 'false' | '(' expr ')'
    NAME    := IDENT ('.' IDENT)*                       # train.state: a component's name first

Numbers are kept exact (:class:`fractions.Fraction` of the decimal as written). Names are not
resolved here: :func:`check` resolves them against a scope and infers types. Nothing is ever
passed to Python's ``eval``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal, NamedTuple, TypeAlias

from ._hints import did_you_mean
from .errors import TaskvetError

__all__ = [
    "BinOp",
    "BoolOp",
    "Call",
    "Compare",
    "Expr",
    "ExprError",
    "Implies",
    "In",
    "Literal_",
    "Name",
    "Neg",
    "Not",
    "Num",
    "Parser",
    "children",
    "names",
    "parse",
    "unparse",
    "walk",
]

KEYWORDS = frozenset({"and", "or", "not", "in", "true", "false"})
COMPARISONS = ("<=", ">=", "==", "!=", "<", ">")


class ExprError(TaskvetError, ValueError):
    """An expression could not be parsed or typed; ``offset`` is the 0-based column in the text."""

    def __init__(self, message: str, offset: int) -> None:
        super().__init__(message)
        self.message = message
        self.offset = offset


@dataclass(frozen=True, slots=True)
class Num:
    """A numeric literal, exact."""

    value: Fraction
    offset: int = 0


@dataclass(frozen=True, slots=True)
class Literal_:
    """``true`` or ``false``."""

    value: bool
    offset: int = 0


@dataclass(frozen=True, slots=True)
class Name:
    """A name: an input, parameter, timer, output, ``state``, or an enum value / state name."""

    id: str
    offset: int = 0


@dataclass(frozen=True, slots=True)
class Not:
    operand: Expr
    offset: int = 0


@dataclass(frozen=True, slots=True)
class BoolOp:
    """``and`` / ``or`` of two or more operands; ``->`` is ``Implies``."""

    op: Literal["and", "or"]
    operands: tuple[Expr, ...]
    offset: int = 0


@dataclass(frozen=True, slots=True)
class Implies:
    """``a -> b``."""

    left: Expr
    right: Expr
    offset: int = 0


@dataclass(frozen=True, slots=True)
class Compare:
    """``a < b <= c``: ``operands`` has one more element than ``ops``."""

    operands: tuple[Expr, ...]
    ops: tuple[str, ...]
    offset: int = 0


@dataclass(frozen=True, slots=True)
class In:
    item: Expr
    options: tuple[Expr, ...]
    offset: int = 0


@dataclass(frozen=True, slots=True)
class BinOp:
    op: Literal["+", "-", "*", "/"]
    left: Expr
    right: Expr
    offset: int = 0


@dataclass(frozen=True, slots=True)
class Neg:
    operand: Expr
    offset: int = 0


@dataclass(frozen=True, slots=True)
class Call:
    """``f(x, ...)``; only the functions a context allows (``prev`` in properties) type-check."""

    func: str
    args: tuple[Expr, ...]
    offset: int = 0


Expr: TypeAlias = Num | Literal_ | Name | Not | BoolOp | Implies | Compare | In | BinOp | Neg | Call


class _Token(NamedTuple):
    kind: str  # "num", "name", "op", "end"
    text: str
    offset: int


_TOKEN_RE = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)"
    r"|(?P<op>->|<=|>=|==|!=|<|>|\+|-|\*|/|\(|\)|\[|\]|,))"
)


def _tokenize(text: str) -> list[_Token]:
    tokens: list[_Token] = []
    pos = 0
    while pos < len(text):
        if text[pos:].strip() == "":
            break
        m = _TOKEN_RE.match(text, pos)
        if m is None or m.lastgroup is None:
            bad = text[pos:].lstrip()
            offset = len(text) - len(bad)
            hint = {
                "&": " (use 'and', 'or', 'not' for logic)",
                "|": " (use 'and', 'or', 'not' for logic)",
                "!": " (use 'not', or '!=' to compare)",
                "=": " (use '==' to compare)",
            }.get(bad[0], "")
            raise ExprError(f"unexpected character {bad[0]!r}{hint}", offset)
        kind = m.lastgroup
        tokens.append(_Token(kind, m.group(kind), m.start(kind)))
        pos = m.end()
    tokens.append(_Token("end", "", len(text)))
    return tokens


class Parser:
    """Recursive descent over the tokens of one expression; subclassed to add levels
    (the LTL parser puts temporal operators above comparisons)."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens = _tokenize(text)
        self.pos = 0

    def peek(self) -> _Token:
        return self.tokens[self.pos]

    def take(self) -> _Token:
        tok = self.tokens[self.pos]
        self.pos += 1
        return tok

    def at(self, text: str) -> bool:
        tok = self.peek()
        return tok.kind in ("op", "name") and tok.text == text

    def expect(self, text: str) -> _Token:
        tok = self.peek()
        if not self.at(text):
            found = "the end of the expression" if tok.kind == "end" else repr(tok.text)
            raise ExprError(f"expected {text!r}, found {found}", tok.offset)
        return self.take()

    def parse(self) -> Expr:
        if self.peek().kind == "end":
            raise ExprError("empty expression", 0)
        node = self.implies()
        tok = self.peek()
        if tok.kind != "end":
            raise ExprError(f"unexpected {tok.text!r} after a complete expression", tok.offset)
        return node

    def implies(self) -> Expr:
        start = self.peek().offset
        left = self.or_()
        if self.at("->"):
            self.take()
            return Implies(left, self.implies(), start)
        return left

    def or_(self) -> Expr:
        start = self.peek().offset
        parts = [self.and_()]
        while self.at("or"):
            self.take()
            parts.append(self.and_())
        return parts[0] if len(parts) == 1 else BoolOp("or", tuple(parts), start)

    def and_(self) -> Expr:
        start = self.peek().offset
        parts = [self.not_()]
        while self.at("and"):
            self.take()
            parts.append(self.not_())
        return parts[0] if len(parts) == 1 else BoolOp("and", tuple(parts), start)

    def not_(self) -> Expr:
        if self.at("not"):
            tok = self.take()
            return Not(self.not_(), tok.offset)
        return self.compare()

    def compare(self) -> Expr:
        start = self.peek().offset
        first = self.sum()
        if self.at("in"):
            self.take()
            self.expect("[")
            options = [self.sum()]
            while self.at(","):
                self.take()
                options.append(self.sum())
            self.expect("]")
            return In(first, tuple(options), start)
        operands = [first]
        ops: list[str] = []
        while self.peek().kind == "op" and self.peek().text in COMPARISONS:
            ops.append(self.take().text)
            operands.append(self.sum())
        if not ops:
            return first
        return Compare(tuple(operands), tuple(ops), start)

    def sum(self) -> Expr:
        left = self.product()
        while self.at("+") or self.at("-"):
            tok = self.take()
            right = self.product()
            left = BinOp("+" if tok.text == "+" else "-", left, right, tok.offset)
        return left

    def product(self) -> Expr:
        left = self.unary()
        while self.at("*") or self.at("/"):
            tok = self.take()
            right = self.unary()
            left = BinOp("*" if tok.text == "*" else "/", left, right, tok.offset)
        return left

    def unary(self) -> Expr:
        if self.at("-"):
            tok = self.take()
            return Neg(self.unary(), tok.offset)
        return self.atom()

    def atom(self) -> Expr:
        tok = self.take()
        if tok.kind == "num":
            return Num(Fraction(tok.text), tok.offset)
        if tok.kind == "name":
            if tok.text in ("true", "false"):
                return Literal_(tok.text == "true", tok.offset)
            if tok.text in KEYWORDS:
                raise ExprError(f"expected a value, found the keyword {tok.text!r}", tok.offset)
            if self.at("("):
                self.take()
                args = [self.implies()]
                while self.at(","):
                    self.take()
                    args.append(self.implies())
                self.expect(")")
                return Call(tok.text, tuple(args), tok.offset)
            return Name(tok.text, tok.offset)
        if tok.kind == "op" and tok.text == "(":
            inner = self.implies()
            self.expect(")")
            return inner
        found = "the end of the expression" if tok.kind == "end" else repr(tok.text)
        raise ExprError(f"expected a value, found {found}", tok.offset)


def parse(text: str) -> Expr:
    """Parse ``text`` into an AST; raise :class:`ExprError` with the column of the problem.

    >>> parse("band > M_tol")
    Compare(operands=(Name(id='band', offset=0), Name(id='M_tol', offset=7)), ops=('>',), offset=0)
    >>> parse("alpha >")
    Traceback (most recent call last):
    ...
    automaton.expr.ExprError: expected a value, found the end of the expression
    """
    return Parser(text).parse()


def children(node: Expr) -> tuple[Expr, ...]:
    """The direct sub-expressions of ``node``, left to right (none for names and literals).

    >>> [unparse(c) for c in children(parse("a < b and not c"))]
    ['a < b', 'not c']
    """
    match node:
        case Not(operand=a) | Neg(operand=a):
            return (a,)
        case BoolOp(operands=ops) | Compare(operands=ops):
            return tuple(ops)
        case In(item=item, options=options):
            return (item, *options)
        case BinOp(left=a, right=b) | Implies(left=a, right=b):
            return (a, b)
        case Call(args=args):
            return tuple(args)
    return ()


def walk(node: Expr) -> Iterator[Expr]:
    """``node`` and every sub-expression, parents before children, left to right.

    >>> [type(n).__name__ for n in walk(parse("-x < 1"))]
    ['Compare', 'Neg', 'Name', 'Num']
    """
    stack = [node]
    while stack:
        current = stack.pop()
        yield current
        stack.extend(reversed(children(current)))


def names(expr: Expr) -> set[str]:
    """Every name the expression mentions (function names excluded).

    >>> sorted(names(parse("state == GTR and alpha >= T_h")))
    ['GTR', 'T_h', 'alpha', 'state']
    """
    return {node.id for node in walk(expr) if isinstance(node, Name)}


def replace(node: Expr, fn: Callable[[Expr], Expr | None]) -> Expr:
    """``node`` with every sub-node for which ``fn`` returns a node replaced by it.

    ``fn`` sees each node top-down; returning None keeps the node and visits its children.

    >>> unparse(replace(parse("a < T and b"), lambda n: Num(Fraction(1)) if n == Name("T", 4)
    ...                 else None))
    'a < 1 and b'
    """
    got = fn(node)
    if got is not None:
        return got

    def r(n: Expr) -> Expr:
        return replace(n, fn)

    match node:
        case Not(operand=a):
            return Not(r(a), node.offset)
        case Neg(operand=a):
            return Neg(r(a), node.offset)
        case BoolOp(op=op, operands=ops):
            return BoolOp(op, tuple(r(a) for a in ops), node.offset)
        case Implies(left=a, right=b):
            return Implies(r(a), r(b), node.offset)
        case Compare(operands=ops, ops=cmps):
            return Compare(tuple(r(a) for a in ops), cmps, node.offset)
        case In(item=item, options=options):
            return In(r(item), tuple(r(o) for o in options), node.offset)
        case BinOp(op=op, left=a, right=b):
            return BinOp(op, r(a), r(b), node.offset)
        case Call(func=f, args=args):
            return Call(f, tuple(r(a) for a in args), node.offset)
    return node


def _num_text(value: Fraction) -> str:
    if value.denominator == 1:
        return str(value.numerator)
    as_float = float(value)
    if Fraction(repr(as_float)) == value:
        return repr(as_float)
    return f"({value.numerator} / {value.denominator})"


def unparse(expr: Expr) -> str:
    """Render an AST back into spec syntax (fully parenthesised where precedence needs it).

    >>> unparse(parse("not (a or b) and x + 1 >= 2 * y"))
    'not (a or b) and x + 1 >= 2 * y'
    """
    return _unparse(expr, 0)


_PREC = {
    "->": 1,
    "or": 2,
    "and": 4,
    "not": 6,
    "cmp": 8,
    "+": 10,
    "-": 10,
    "*": 12,
    "/": 12,
    "neg": 14,
}


def _unparse(node: Expr, outer: int) -> str:
    match node:
        case Num(value=v):
            text, prec = _num_text(v), 16
        case Literal_(value=v):
            text, prec = ("true" if v else "false"), 16
        case Name(id=ident):
            text, prec = ident, 16
        case Call(func=f, args=args):
            text, prec = f"{f}({', '.join(_unparse(a, 0) for a in args)})", 16
        case Not(operand=a):
            text, prec = f"not {_unparse(a, _PREC['not'])}", _PREC["not"]
        case BoolOp(op=op, operands=ops):
            p = _PREC[op]
            text, prec = f" {op} ".join(_unparse(a, p + 1) for a in ops), p
        case Implies(left=a, right=b):
            p = _PREC["->"]
            text, prec = f"{_unparse(a, p + 1)} -> {_unparse(b, p)}", p
        case Compare(operands=ops, ops=cmps):
            p = _PREC["cmp"]
            parts = [_unparse(ops[0], p + 1)]
            for cmp, operand in zip(cmps, ops[1:], strict=True):
                parts.append(f"{cmp} {_unparse(operand, p + 1)}")
            text, prec = " ".join(parts), p
        case In(item=item, options=options):
            p = _PREC["cmp"]
            opts = ", ".join(_unparse(o, 0) for o in options)
            text, prec = f"{_unparse(item, p + 1)} in [{opts}]", p
        case BinOp(op=op, left=a, right=b):
            p = _PREC[op]
            text, prec = f"{_unparse(a, p)} {op} {_unparse(b, p + 1)}", p
        case Neg(operand=a):
            text, prec = f"-{_unparse(a, _PREC['neg'])}", _PREC["neg"]
    return f"({text})" if prec < outer else text


# --------------------------------------------------------------------------- typing


@dataclass(frozen=True, slots=True)
class EnumType:
    """The type of an enum input or output, or of ``state`` (whose values are the state names)."""

    name: str
    values: tuple[str, ...]


Type: TypeAlias = Literal["bool", "num"] | EnumType


class VarInfo(NamedTuple):
    """What a name in scope is, for :func:`check`."""

    kind: Literal["input", "parameter", "timer", "output", "state"]
    type: Type
    real: bool = False  # a real-valued input or output: compared as an IEEE double


class _Sym(NamedTuple):
    """A bare name that is not a variable: an enum value or state name, typed by its context."""

    name: str
    offset: int


def describe(t: Type | _Sym) -> str:
    if isinstance(t, _Sym):
        return f"the value {t.name}"
    if isinstance(t, EnumType):
        return f"an enum ({t.name})"
    return {"bool": "a boolean", "num": "a number"}[t]


def check(
    expr: Expr,
    scope: Mapping[str, VarInfo],
    *,
    want: Type = "bool",
    functions: frozenset[str] = frozenset(),
) -> Type:
    """Type-check ``expr`` against ``scope``; raise :class:`ExprError` on the first problem.

    ``want`` is the type the context needs. ``functions`` lists the calls allowed (``prev``).

    >>> scope = {"alpha": VarInfo("input", "num", real=True), "T_h": VarInfo("parameter", "num")}
    >>> check(parse("alpha >= T_h"), scope)
    'bool'
    >>> check(parse("alpha + 1"), scope)
    Traceback (most recent call last):
    ...
    automaton.expr.ExprError: expected a boolean, got a number
    """
    got = _Checker(scope, functions).infer(expr)
    if isinstance(got, _Sym):
        raise ExprError(_unknown_or_bare(got, scope, want), got.offset)
    if not _compatible(got, want):
        raise ExprError(f"expected {describe(want)}, got {describe(got)}", _offset(expr))
    return got


def _offset(node: Expr) -> int:
    return node.offset


def _compatible(got: Type, want: Type) -> bool:
    if isinstance(want, EnumType):
        return isinstance(got, EnumType) and bool(set(got.values) & set(want.values))
    return got == want


def _unknown_or_bare(sym: _Sym, scope: Mapping[str, VarInfo], want: Type) -> str:
    if isinstance(want, EnumType):
        return f"{sym.name!r} is not a value of {want.name} (values: {', '.join(want.values)})"
    known = set(scope)
    for info in scope.values():
        if isinstance(info.type, EnumType):
            known.update(info.type.values)
    if sym.name in known:
        return f"{sym.name!r} is a value, not {describe(want)}; compare it, e.g. 'x == {sym.name}'"
    return f"unknown name {sym.name!r}{did_you_mean(sym.name, sorted(scope))}"


class _Checker:
    def __init__(self, scope: Mapping[str, VarInfo], functions: frozenset[str]) -> None:
        self.scope = scope
        self.functions = functions

    def infer(self, node: Expr) -> Type | _Sym:
        match node:
            case Num():
                return "num"
            case Literal_():
                return "bool"
            case Name(id=ident, offset=off):
                info = self.scope.get(ident)
                return _Sym(ident, off) if info is None else info.type
            case Not(operand=a):
                self.need(a, "bool")
                return "bool"
            case BoolOp(operands=ops):
                for a in ops:
                    self.need(a, "bool")
                return "bool"
            case Implies(left=a, right=b):
                self.need(a, "bool")
                self.need(b, "bool")
                return "bool"
            case Neg(operand=a):
                self.need(a, "num")
                return "num"
            case BinOp(left=a, right=b):
                self.need(a, "num")
                self.need(b, "num")
                return "num"
            case Compare(operands=ops, ops=cmps):
                types = [self.infer(a) for a in ops]
                for i, cmp in enumerate(cmps):
                    self.comparable(ops[i], types[i], ops[i + 1], types[i + 1], cmp)
                return "bool"
            case In(item=item, options=options):
                t_item = self.infer(item)
                if isinstance(t_item, _Sym):
                    raise ExprError(_unknown_or_bare(t_item, self.scope, "num"), t_item.offset)
                for opt in options:
                    self.comparable(item, t_item, opt, self.infer(opt), "in")
                return "bool"
            case Call(func=f, args=args, offset=off):
                if f not in self.functions:
                    allowed = ", ".join(sorted(self.functions)) or "none here"
                    raise ExprError(f"unknown function {f!r} (allowed: {allowed})", off)
                if len(args) != 1:
                    raise ExprError(f"{f}() takes exactly one argument", off)
                (arg,) = args
                t = self.infer(arg)
                if isinstance(t, _Sym):
                    raise ExprError(_unknown_or_bare(t, self.scope, "num"), t.offset)
                return t
        raise AssertionError(node)  # pragma: no cover - exhaustive match

    def need(self, node: Expr, want: Type) -> None:
        got = self.infer(node)
        if isinstance(got, _Sym):
            raise ExprError(_unknown_or_bare(got, self.scope, want), got.offset)
        if got != want:
            raise ExprError(f"expected {describe(want)}, got {describe(got)}", node.offset)

    def comparable(self, a: Expr, ta: Type | _Sym, b: Expr, tb: Type | _Sym, op: str) -> None:
        if isinstance(ta, _Sym) and isinstance(tb, _Sym):
            raise ExprError(
                _unknown_or_bare(ta, self.scope, "num")
                if ta.name not in self._all_values()
                else f"comparing two values ({ta.name}, {tb.name}); compare a variable",
                ta.offset,
            )
        if isinstance(ta, _Sym) or isinstance(tb, _Sym):
            sym, other, other_node = (ta, tb, b) if isinstance(ta, _Sym) else (tb, ta, a)
            assert isinstance(sym, _Sym) and not isinstance(other, _Sym)
            if not isinstance(other, EnumType):
                raise ExprError(_unknown_or_bare(sym, self.scope, other), sym.offset)
            if sym.name not in other.values:
                raise ExprError(_unknown_or_bare(sym, self.scope, other), sym.offset)
            if op not in ("==", "!=", "in"):
                raise ExprError(f"{op!r} does not order enum values; use == or !=", a.offset)
            del other_node
            return
        ordered = op in ("<", "<=", ">", ">=")
        if ordered and (ta != "num" or tb != "num"):
            bad, node = (ta, a) if ta != "num" else (tb, b)
            raise ExprError(f"{op!r} needs numbers, got {describe(bad)}", node.offset)
        if isinstance(ta, EnumType) and isinstance(tb, EnumType):
            if not set(ta.values) & set(tb.values):
                raise ExprError(
                    f"{ta.name} and {tb.name} share no value, so they are never equal", a.offset
                )
            return
        if ta != tb:
            raise ExprError(f"cannot compare {describe(ta)} with {describe(tb)}", b.offset)

    def _all_values(self) -> set[str]:
        out: set[str] = set()
        for info in self.scope.values():
            if isinstance(info.type, EnumType):
                out.update(info.type.values)
        return out
