"""Storm (stormpy) as an independent engine for the exported product: the one module that
imports it. stormpy is a test dependency (``taskvet[dev]``), not needed to compute risks."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from automaton.errors import TaskvetError

__all__ = ["METHOD", "StormUnavailableError", "storm_values"]

METHOD = "state elimination"
"""Storm's solver here: its elimination solver, a direct method (the states are eliminated one
by one). Storm's default iterative solvers stop at a 1e-6 change per iteration and are off by
up to 3e-4 relative on the bundled product,
whose slowly mixing classes (the supervisor waiting for a reading the network rarely gives)
also keep its sound value iteration from converging in useful time."""


class StormUnavailableError(TaskvetError, ImportError):
    """stormpy is not installed."""


def storm_values(model_path: Path, props_path: Path) -> list[float]:
    """Every property of ``props_path`` (one a line, in PRISM syntax) checked by Storm on the
    PRISM model at ``model_path``: its value at the initial state, in the file's order."""
    stormpy = _stormpy()
    program = stormpy.parse_prism_program(str(model_path))
    props = stormpy.parse_properties(";".join(props_path.read_text().splitlines()), program)
    model = stormpy.build_model(program, props)
    env = _direct_environment(stormpy)
    return [
        float(stormpy.model_checking(model, prop, environment=env).get_value(
            model.initial_states[0]))
        for prop in props
    ]


def _direct_environment(stormpy: Any) -> Any:
    env = stormpy.Environment()
    env.solver().set_linear_equation_solver_type(
        stormpy.environments.EquationSolverType.ELIMINATION
    )
    return env


def _stormpy() -> Any:
    try:
        import stormpy
        import stormpy.environments
    except ImportError as e:
        raise StormUnavailableError(
            "the Storm cross-check needs stormpy (pip install 'taskvet[dev]')"
        ) from e
    return stormpy
