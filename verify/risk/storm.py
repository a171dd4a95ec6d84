"""Storm (stormpy) as an independent engine for the exported product: the one module that
imports it. stormpy is a test dependency (``taskvet[dev]``), not needed to compute risks."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from automaton.errors import TaskvetError

__all__ = ["PRECISION", "StormUnavailableError", "storm_values"]

PRECISION = 1e-13
"""Relative precision of Storm's sound value iteration. Storm's default solvers (Jacobi, or
Eigen's GMRES) stop at a 1e-6 change per iteration, which on the bundled product leaves them
off by up to 3e-4 relative; sound value iteration stops only when the value is provably this
close."""


class StormUnavailableError(TaskvetError, ImportError):
    """stormpy is not installed."""


def storm_values(model_path: Path, props_path: Path) -> list[float]:
    """Every property of ``props_path`` (one a line, in PRISM syntax) checked by Storm on the
    PRISM model at ``model_path``: its value at the initial state, in the file's order."""
    stormpy = _stormpy()
    program = stormpy.parse_prism_program(str(model_path))
    props = stormpy.parse_properties(";".join(props_path.read_text().splitlines()), program)
    model = stormpy.build_model(program, props)
    env = _sound_environment(stormpy)
    return [
        float(stormpy.model_checking(model, prop, environment=env).get_value(
            model.initial_states[0]))
        for prop in props
    ]


def _sound_environment(stormpy: Any) -> Any:
    env = stormpy.Environment()
    solver = env.solver()
    solver.set_linear_equation_solver_type(stormpy.environments.EquationSolverType.NATIVE)
    native = solver.native()
    native.method = stormpy.environments.NativeLinearEquationSolverMethod.SOUND_VALUE_ITERATION
    native.precision = stormpy.Rational(PRECISION)
    native.relative_termination_criterion = True
    solver.force_soundness = True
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
