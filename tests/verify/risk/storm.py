"""Storm as the independent solver of the exported PRISM models."""

from __future__ import annotations

from pathlib import Path
from typing import Any

# Sound value iteration stops only when the true value is provably within this relative
# distance; Storm's default solvers (Jacobi, Eigen's GMRES) stop at 1e-6 and can be off by
# far more than that on slowly mixing chains.
PRECISION = 1e-13


def storm_values(stormpy: Any, model_path: Path, props_path: Path) -> list[float]:
    """Every property of ``props_path`` (one a line, as PRISM writes them) checked by Storm on
    the model of ``model_path``, at its initial state."""
    program = stormpy.parse_prism_program(str(model_path))
    props = stormpy.parse_properties(";".join(props_path.read_text().splitlines()), program)
    model = stormpy.build_model(program, props)
    env = stormpy.Environment()
    solver = env.solver()
    solver.set_linear_equation_solver_type(stormpy.environments.EquationSolverType.NATIVE)
    native = solver.native()
    native.method = stormpy.environments.NativeLinearEquationSolverMethod.SOUND_VALUE_ITERATION
    native.precision = stormpy.Rational(PRECISION)
    native.relative_termination_criterion = True
    solver.force_soundness = True
    return [
        stormpy.model_checking(model, prop, environment=env).get_value(model.initial_states[0])
        for prop in props
    ]
