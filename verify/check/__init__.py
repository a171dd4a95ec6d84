"""Exact checking: the finite abstraction of a supervisor, the property checks and built-in
checks over it, counterexample lassos, and mutation analysis of a property suite.

It imports ``automaton`` and ``verify.logic``.
"""

from verify.check.abstraction import INVALID, Abstraction, Config, Edge, build
from verify.check.checker import Counterexample, Report, Result, check
from verify.check.mutation import Mutant, MutationRun, mutants, mutation_run

__all__ = [
    "INVALID",
    "Abstraction",
    "Config",
    "Counterexample",
    "Edge",
    "Mutant",
    "MutationRun",
    "Report",
    "Result",
    "build",
    "check",
    "mutants",
    "mutation_run",
]
