"""``risks:`` of a spec: probabilistic properties over the product of the supervisor with a
perception error model and a task model.

Each entry has a ``name`` (optional ``requirement``, ``description``) and one of

- ``probability: FORMULA`` with ``bound: "<= 1e-3"`` and optional ``within: "120 s"`` (or
  ``N ticks``). FORMULA is ``F A`` (A happens on some tick of the task), ``G A`` (on every
  tick), or ``A U B`` (B happens, A on every tick before it); A and B are expressions of the
  spec language over its names and ``truth`` (the true action), or the built-in atoms
  ``misread``, ``ui_entry``, ``tick``;
- ``expected: ticks | ui_entries | misread_transitions`` with ``until: EXPR`` and ``bound``:
  the expected sum over the task's ticks up to the first one where EXPR holds.

A task starts in the initial state and ends when the supervisor first enters a final state.
Errors are spec errors at FILE:LINE:COL like every other.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from fractions import Fraction
from typing import Any, Literal

from automaton import Spec, SpecError
from automaton import expr as ex
from automaton.analysis import over_product, scope_of
from automaton.errors import Problem
from verify.logic.ltl import check_prev
from verify.risk.product import BUILTIN_ATOMS, TRUTH, with_truth

__all__ = ["REWARDS", "Risk", "parse_risks"]

REWARDS: Mapping[str, str] = {
    "ticks": "tick",
    "ui_entries": "ui_entry",
    "misread_transitions": "misread",
}
"""Each reward of ``expected:``, and the built-in atom it counts."""

_BOUND = re.compile(r"\s*(<=|<|>=|>)\s*([0-9.eE+-]+)\s*\Z")
_WITHIN = re.compile(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*(ticks?|s)\s*\Z")
_KEYS = (
    "name",
    "requirement",
    "description",
    "probability",
    "expected",
    "until",
    "bound",
    "within",
)


@dataclasses.dataclass(frozen=True)
class Risk:
    """One parsed risk. ``operator`` is ``F``, ``G`` or ``U``; ``left`` / ``right`` are atom
    texts (``left`` is None for F and G); ``atoms`` maps each atom text to its expression, or
    to the built-in's name."""

    name: str
    kind: Literal["probability", "expected"]
    text: str
    bound_op: str
    bound: float
    path: str
    line: int
    requirement: str | None = None
    description: str = ""
    operator: str = "F"
    left: str | None = None
    right: str = ""
    within: int | None = None
    reward: str | None = None
    atoms: Mapping[str, ex.Expr | str] = dataclasses.field(default_factory=dict)

    def holds(self, value: float) -> bool:
        return {
            "<=": value <= self.bound,
            "<": value < self.bound,
            ">=": value >= self.bound,
            ">": value > self.bound,
        }[self.bound_op]


def parse_risks(spec: Spec, actions: tuple[str, ...]) -> tuple[Risk, ...]:
    """The spec's risks; :class:`~automaton.SpecError` lists every problem."""
    reader = _RiskReader(spec, actions)
    out = [r for k, raw in enumerate(spec.risks) if (r := reader.read(k, raw)) is not None]
    if reader.problems:
        raise SpecError(reader.problems)
    return tuple(out)


class _RiskReader:
    def __init__(self, spec: Spec, actions: tuple[str, ...]) -> None:
        self.spec = spec
        self.scope = scope_of(with_truth(spec, actions), outputs=True)
        self.problems: list[Problem] = []
        self.seen: set[str] = set()

    def err(self, where: str, message: str, offset: int = 0) -> None:
        self.problems.append(self.spec.source.problem(where, message, offset))

    def read(self, index: int, raw: Any) -> Risk | None:
        path = f"$.risks[{index}]"
        if not isinstance(raw, dict):
            self.err(path, f"a risk must be a mapping with a name, got {raw!r}")
            return None
        for key in raw:
            if key not in _KEYS:
                self.err(f"{path}.{key}", f"unknown key {key!r} in a risk ({', '.join(_KEYS)})")
        name = raw.get("name")
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_\-]*", name):
            self.err(path, "a risk needs a name (letters, digits, _ and -)")
            return None
        if name in self.seen:
            self.err(f"{path}.name", f"duplicate risk name {name!r}")
            return None
        self.seen.add(name)
        bound = self._bound(path, raw.get("bound"))
        node = self.spec.source.node(path)
        requirement = raw.get("requirement")
        if requirement is not None and requirement not in self.spec.requirements:
            self.err(
                f"{path}.requirement", f"risk {name} names unknown requirement {requirement!r}"
            )
        desc = raw.get("description")
        base = {
            "name": name,
            "path": path,
            "line": node.line if node is not None else 0,
            "requirement": requirement if isinstance(requirement, str) else None,
            "description": desc if isinstance(desc, str) else "",
        }
        if ("probability" in raw) == ("expected" in raw):
            self.err(path, f"risk {name} needs exactly one of 'probability' and 'expected'")
            return None
        if bound is None:
            return None
        if "probability" in raw:
            return self._probability(path, raw, bound, base)
        return self._expected(path, raw, bound, base)

    def _bound(self, path: str, value: Any) -> tuple[str, float] | None:
        m = _BOUND.match(value) if isinstance(value, str) else None
        if m is None:
            self.err(f"{path}.bound" if value is not None else path,
                     f"a risk needs a bound such as '<= 1e-3', got {value!r}")
            return None
        try:
            number = float(m.group(2))
        except ValueError:
            self.err(f"{path}.bound", f"the bound {value!r} is not a number")
            return None
        return m.group(1), number

    def _probability(
        self, path: str, raw: dict[str, Any], bound: tuple[str, float], base: dict[str, Any]
    ) -> Risk | None:
        text = raw["probability"]
        where = f"{path}.probability"
        if not isinstance(text, str):
            self.err(where, f"a probability needs a formula such as 'F misread', got {text!r}")
            return None
        split = _split(text)
        if split is None:
            self.err(where, f"write the formula as 'F A', 'G A' or 'A U B', got {text!r}")
            return None
        operator, left, right = split
        atoms: dict[str, ex.Expr | str] = {}
        for part in (left, right):
            if part is not None:
                atom = self._atom(where, part, text.find(part))
                if atom is None:
                    return None
                atoms[part] = atom
        within = None
        if "within" in raw:
            within = self._within(f"{path}.within", raw["within"])
            if within is None:
                return None
        return Risk(kind="probability", text=text, bound_op=bound[0], bound=bound[1],
                    operator=operator, left=left, right=right, within=within, atoms=atoms, **base)

    def _expected(
        self, path: str, raw: dict[str, Any], bound: tuple[str, float], base: dict[str, Any]
    ) -> Risk | None:
        reward = raw["expected"]
        if reward not in REWARDS:
            self.err(
                f"{path}.expected", f"expected takes one of {', '.join(REWARDS)}, got {reward!r}"
            )
            return None
        until = raw.get("until")
        if not isinstance(until, str | bool):
            self.err(path, "an expected reward needs 'until: EXPR' (e.g. 'until: state == End')")
            return None
        text = "true" if until is True else "false" if until is False else until
        atom = self._atom(f"{path}.until", text, 0)
        if atom is None:
            return None
        return Risk(kind="expected", text=f"{reward} until {text}", bound_op=bound[0],
                    bound=bound[1], right=text, reward=reward,
                    atoms={text: atom, REWARDS[reward]: REWARDS[reward]}, **base)

    def _atom(self, where: str, text: str, offset: int) -> ex.Expr | str | None:
        stripped = text.strip()
        if stripped in BUILTIN_ATOMS:
            return stripped
        try:
            tree = ex.parse(stripped)
            ex.check(tree, self.scope, functions=frozenset({"prev"}))
            check_prev(tree, self.spec)
        except ex.ExprError as exc:
            self.err(where, f"{exc.message} (in {text!r})", max(offset, 0) + exc.offset)
            return None
        return over_product(tree, self.spec)

    def _within(self, where: str, value: Any) -> int | None:
        m = _WITHIN.match(value) if isinstance(value, str) else None
        if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
            return value
        if m is None:
            self.err(where, f"within takes 'N ticks' or 'X s', got {value!r}")
            return None
        amount = Fraction(m.group(1))
        ticks = amount if m.group(2).startswith("tick") else amount / self.spec.period
        if ticks.denominator != 1:
            self.err(where, f"within {value!r} is not a whole number of ticks")
            return None
        return int(ticks)


def _split(text: str) -> tuple[str, str | None, str] | None:
    """``F A`` / ``G A`` / ``A U B`` at the top level of ``text`` (outside brackets)."""
    body = text.strip()
    for op in ("F", "G"):
        if re.match(rf"{op}\s", body) or body.startswith(f"{op}("):
            return op, None, body[1:].strip()
    depth = 0
    for k, ch in enumerate(body):
        depth += ch in "(["
        depth -= ch in ")]"
        if depth == 0 and body[k : k + 3] == " U ":
            return "U", body[:k].strip(), body[k + 3 :].strip()
    return None


del TRUTH
