"""The typed, frozen model of a spec: what :func:`automaton.load` returns.

A :class:`Spec` is plain data: every collection is a tuple or a read-only mapping, every value
type is a frozen slotted dataclass. It says *what* the automaton is; :func:`automaton.compile`
turns it into something that runs.

    >>> from automaton import load
    >>> spec = load("specs/pick_and_place.yaml")
    >>> spec.initial_state, spec.on_invalid
    ('I', 'ERR')
    >>> [t.name for t in spec.transitions][:2]
    ['low_confidence', 'ack_error']
"""

from __future__ import annotations

import copyreg
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from types import MappingProxyType
from typing import Any, Literal, TypeAlias

from ._source import SourceMap
from .expr import Expr

__all__ = [
    "RISK_CONTROLS",
    "SEVERITIES",
    "BoolDomain",
    "Component",
    "Domain",
    "EnumDomain",
    "Hazard",
    "Hold",
    "Input",
    "Output",
    "OutputValue",
    "Parameter",
    "RealDomain",
    "Requirement",
    "RiskControl",
    "RiskMatrix",
    "Severity",
    "Spec",
    "State",
    "Timer",
    "Transition",
    "Update",
    "Value",
    "Variable",
]

Value: TypeAlias = str | float | bool
"""A concrete value: an enum value (str), a real (float) or a bool."""


@dataclass(frozen=True, slots=True)
class EnumDomain:
    """``{type: enum, values: [...]}``: one of the listed names."""

    values: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class RealDomain:
    """``{type: real, min: .., max: ..}``: a finite IEEE double within the closed bounds."""

    min: float = float("-inf")
    max: float = float("inf")


@dataclass(frozen=True, slots=True)
class BoolDomain:
    """``{type: bool}``."""


Domain: TypeAlias = EnumDomain | RealDomain | BoolDomain


@dataclass(frozen=True, slots=True)
class Parameter:
    """A named constant. ``value`` is exact (the decimal as written)."""

    name: str
    value: Fraction

    @property
    def float_value(self) -> float:
        """The IEEE double nearest to the value, as a real input is compared with it."""
        return float(self.value)


@dataclass(frozen=True, slots=True)
class Input:
    """An input of every sample; ``default`` (None when there is none) fills an omitted field."""

    name: str
    domain: Domain
    default: Value | None = None
    description: str = ""


@dataclass(frozen=True, slots=True)
class Output:
    """An output; every state gives it a value."""

    name: str
    domain: Domain
    description: str = ""


@dataclass(frozen=True, slots=True)
class Timer:
    """Consecutive ticks (this one included) on which ``while_`` held; reads as seconds."""

    name: str
    while_: Expr
    text: str
    description: str = ""


@dataclass(frozen=True, slots=True)
class Hold:
    """An output that keeps its last value."""


OutputValue: TypeAlias = Value | Hold | Expr
"""What a state gives an output: a constant, :class:`Hold`, or an expression."""


@dataclass(frozen=True, slots=True)
class State:
    name: str
    outputs: Mapping[str, OutputValue]
    initial: bool = False
    final: bool = False
    description: str = ""


@dataclass(frozen=True, slots=True)
class Transition:
    """One entry of ``transitions``; ``sources`` are the states its ``from`` matches."""

    index: int
    name: str
    sources: tuple[str, ...]
    target: str
    when: Expr
    when_text: str
    reset: tuple[str, ...] = ()
    description: str = ""

    @property
    def path(self) -> str:
        return f"$.transitions[{self.index}]"


@dataclass(frozen=True, slots=True)
class Variable:
    """A bounded variable of a component: an integer in ``[min, max]`` (a
    :class:`RealDomain` with integer bounds), a bool or an enum."""

    name: str
    domain: Domain
    initial: Value
    description: str = ""

    @property
    def integer(self) -> bool:
        return isinstance(self.domain, RealDomain)


@dataclass(frozen=True, slots=True)
class Update:
    """What a component's transition does: the transition (in the component's own names) and
    the variables it sets (``set: {n: n + 1}``), each to an expression of the tick before."""

    transition: Transition
    sets: tuple[tuple[str, Expr, str], ...] = ()  # (variable, expression, its text)


@dataclass(frozen=True, slots=True)
class Component:
    """One automaton of a spec with ``components:`` (or with ``variables:``), as written.

    Every component steps on every tick, in ``Spec.components`` order (the loader orders them
    so that a component reading another's same-tick state, variables or outputs comes after
    it). An ``environment`` component models the plant or the people: it is verified with
    the supervisor but never ships in it. With ``choice`` (``choice: any``) every enabled
    transition is a possible successor, not only the first.
    """

    name: str
    states: Mapping[str, State]
    timers: Mapping[str, Timer]
    outputs: Mapping[str, Output]
    variables: Mapping[str, Variable]
    updates: tuple[Update, ...]
    on_invalid: str | None = None
    environment: bool = False
    choice: bool = False
    description: str = ""
    qualified: bool = True  # False: the one component of a spec with top-level variables

    def qualify(self, name: str) -> str:
        """The spec-wide name of one of this component's timers, outputs or variables."""
        return f"{self.name}.{name}" if self.qualified else name

    @property
    def initial_state(self) -> str:
        return next(s.name for s in self.states.values() if s.initial)


Severity: TypeAlias = Literal["negligible", "minor", "serious", "critical", "catastrophic"]
"""How bad a hazard's harm is, on a fixed five-level scale (after ISO 14971's examples)."""

SEVERITIES: tuple[Severity, ...] = ("negligible", "minor", "serious", "critical", "catastrophic")
"""The severity scale, least severe first:

* ``negligible``: inconvenience or temporary discomfort, no intervention needed;
* ``minor``: temporary injury or impairment that needs no surgical intervention;
* ``serious``: injury or impairment that needs intervention (e.g. a repair of tissue);
* ``critical``: permanent impairment or life-threatening injury;
* ``catastrophic``: death.
"""


@dataclass(frozen=True, slots=True)
class Hazard:
    """One entry of ``hazards``: a situation that can lead to harm.

    ``severity`` is one of :data:`SEVERITIES`.

    >>> Hazard("the arm moves while perception has failed", "tissue injury", "serious").severity
    'serious'
    """

    description: str
    harm: str
    severity: Severity


RiskControl: TypeAlias = Literal[
    "inherent safety by design", "protective measure", "information for safety"
]
"""The type of a risk-control measure, in ISO 14971's order of priority."""

RISK_CONTROLS: tuple[RiskControl, ...] = (
    "inherent safety by design", "protective measure", "information for safety"
)


@dataclass(frozen=True, slots=True)
class Requirement:
    """One entry of ``requirements``: what must hold, the hazards (names) it mitigates, and
    the type of risk control it is (``control:``, one of :data:`RISK_CONTROLS`; None when the
    spec does not say)."""

    text: str
    hazards: tuple[str, ...]
    control: RiskControl | None = None


@dataclass(frozen=True, slots=True)
class RiskMatrix:
    """``risk:``: the risk matrix of the spec's risk-management plan (ISO 14971).

    ``probabilities`` are the probability levels, least probable first; ``levels[severity]``
    gives the risk level of each probability level; ``acceptable`` lists the risk levels that
    are acceptable without further risk control. ``per_task`` (optional, one per level,
    increasing, the last 1) is each level's upper bound on the probability per task, so a
    probability computed by ``taskvet risk`` falls in a level.

    >>> m = RiskMatrix(("remote", "frequent"), {"serious": ("low", "high")}, ("low",),
    ...                per_task=(0.01, 1.0))
    >>> m.level("serious", "frequent"), m.is_acceptable("low"), m.level_of(0.005)
    ('high', True, 'remote')
    """

    probabilities: tuple[str, ...]
    levels: Mapping[str, tuple[str, ...]]
    acceptable: tuple[str, ...]
    per_task: tuple[float, ...] = ()

    def level(self, severity: str, probability: str) -> str:
        """The risk level of a harm of ``severity`` at ``probability``."""
        return self.levels[severity][self.probabilities.index(probability)]

    def level_of(self, probability: float) -> str | None:
        """The probability level a probability per task falls in (the first whose bound it
        does not exceed); None without ``per_task``."""
        if not self.per_task:
            return None
        for name, bound in zip(self.probabilities, self.per_task, strict=True):
            if probability <= bound:
                return name
        return None

    def is_acceptable(self, level: str) -> bool:
        return level in self.acceptable


@dataclass(frozen=True, slots=True)
class Spec:
    """A loaded, validated spec. Build it with :func:`automaton.load`."""

    name: str
    period: Fraction
    parameters: Mapping[str, Parameter]
    inputs: Mapping[str, Input]
    timers: Mapping[str, Timer]
    outputs: Mapping[str, Output]
    states: Mapping[str, State]
    on_invalid: str
    transitions: tuple[Transition, ...]
    description: str = ""
    constraints: tuple[tuple[Expr, str], ...] = ()  # (expression, text) over parameters
    properties: tuple[Any, ...] = ()
    assumptions: tuple[Any, ...] = ()
    risks: tuple[Any, ...] = ()  # probabilistic properties, read by verify.risk
    hazards: Mapping[str, Hazard] = field(default_factory=dict)
    requirements: Mapping[str, Requirement] = field(default_factory=dict)
    file: str = "<string>"
    sha256: str = ""
    source: SourceMap = field(default_factory=lambda: SourceMap("<string>", None), compare=False)
    risk: RiskMatrix | None = None
    # A composed spec: its components as written, and per state of the product the location
    # of each component and the value of each variable (empty for a plain automaton).
    components: tuple[Component, ...] = ()
    places: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    # The inputs a component drives instead of the world: input -> (component, output).
    feeds: Mapping[str, tuple[str, str]] = field(default_factory=dict)

    @property
    def initial_state(self) -> str:
        """The name of the one initial state."""
        return next(s.name for s in self.states.values() if s.initial)

    @property
    def state_names(self) -> tuple[str, ...]:
        """State names in the order they were written; ``run_batch`` codes index this tuple."""
        return tuple(self.states)

    @property
    def final_states(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states.values() if s.final)


def _read_only(items: dict[Any, Any]) -> MappingProxyType[Any, Any]:
    return MappingProxyType(items)


def _reduce_read_only(
    m: MappingProxyType[Any, Any],
) -> tuple[Callable[[dict[Any, Any]], MappingProxyType[Any, Any]], tuple[dict[Any, Any]]]:
    return _read_only, (dict(m),)


# A Spec holds read-only mappings; pickled as plain dicts, so that specs (mutants included)
# can go to worker processes.
copyreg.pickle(MappingProxyType, _reduce_read_only)
