"""The property language: properties and assumptions of a spec, LTL with past operators and
its Büchi automata, and the code that evaluates a property on a tick.

It imports ``automaton`` only; the checker, the fuzzer and the exporter build on it.
"""

from verify.logic.ltl import FALSE, TRUE, Atom, Binary, Formula, Unary, parse_ltl
from verify.logic.properties import (
    KINDS,
    Assumption,
    Property,
    parse_assumptions,
    parse_properties,
)

__all__ = [
    "FALSE",
    "KINDS",
    "TRUE",
    "Assumption",
    "Atom",
    "Binary",
    "Formula",
    "Property",
    "Unary",
    "parse_assumptions",
    "parse_ltl",
    "parse_properties",
]
