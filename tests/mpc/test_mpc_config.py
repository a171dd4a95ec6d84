"""Config validation, argument errors, light import, missing extra."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from automaton.errors import TaskvetError
from mpc import Capsule, MPCConfig, MPCConfigError, MPCInputError, MPCStatus, Obstacle


def test_import_mpc_is_light() -> None:
    code = (
        "import sys, mpc; mpc.MPCConfig(trocars=((0.0, 0.1),)); "
        "print('casadi' in sys.modules, 'fcl' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_missing_extra_is_reported_with_install_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    import mpc._solvers as solvers

    monkeypatch.setattr(solvers, "_CASADI", None)
    monkeypatch.setitem(sys.modules, "casadi", None)
    from mpc import MPC, MissingExtraError

    with pytest.raises(MissingExtraError, match=r"pip install 'taskvet\[mpc\]'"):
        MPC(MPCConfig(trocars=((0.0, 0.1),)))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"horizon": 0}, "horizon"),
        ({"horizon": 2.5}, "horizon"),
        ({"u_max": -1.0}, "u_max"),
        ({"d_s": -0.001}, "d_s"),
        ({"tool_radius": -0.001}, "tool_radius"),
        ({"solver": "qrqp"}, "solver"),
        ({"speed_generators": 1}, "speed_generators"),
        ({"speed_generators": True}, "speed_generators"),
        ({"trocars": ((0.0, 0.0, 0.1),), "speed_generators": 5}, "3, 4, 6, 10 for a 3D"),
        ({"trocars": ()}, "trocars"),
        ({"trocars": ((0.0, 0.1), (0.0, 0.1, 0.0))}, "same dimension"),
        ({"trocars": ((0.0, float("inf")),)}, "finite"),
    ],
)
def test_bad_config_is_a_clear_error(kwargs: dict[str, object], match: str) -> None:
    base: dict[str, object] = {"trocars": ((0.0, 0.1),)}
    base.update(kwargs)
    with pytest.raises(MPCConfigError, match=match) as err:
        MPCConfig(**base)  # type: ignore[arg-type]
    assert isinstance(err.value, TaskvetError) and isinstance(err.value, ValueError)


def test_config_is_frozen_and_derives_shape() -> None:
    cfg = MPCConfig(trocars=((0.06, 0.0, 0.1), (-0.06, 0.0, 0.1)))
    assert (cfg.n_arms, cfg.dim) == (2, 3)
    assert cfg.speed_efficiency == pytest.approx(3**-0.5)  # the default cube
    with pytest.raises(AttributeError):
        cfg.dt = 0.2  # type: ignore[misc]


@pytest.fixture(scope="module")
def ctrl():  # type: ignore[no-untyped-def]
    pytest.importorskip("casadi")
    pytest.importorskip("fcl")
    from mpc import MPC

    return MPC(MPCConfig(trocars=((0.0, 0.12),), horizon=8))


@pytest.mark.parametrize(
    ("x", "goal", "alpha", "match"),
    [
        ([np.nan, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0, "finite"),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1.5, "alpha"),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], -0.1, "alpha"),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], float("nan"), "alpha"),
        ([0.0, 0.0], [0.0, 0.0, 0.0], 1.0, "shape"),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], 1.0, "shape"),
    ],
)
def test_bad_step_arguments_raise(ctrl, x, goal, alpha, match) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(MPCInputError, match=match):
        ctrl.step(x, goal, alpha)


def test_bad_obstacle_raises(ctrl) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(MPCInputError, match="Obstacle"):
        ctrl.step([0.0, 0.0, 0.0], [0.01, 0.0, 0.0], 1.0, ["not an obstacle"])
    three_d = Obstacle(Capsule((0, 0, 0), (0, 0, 1), 0.01))
    with pytest.raises(MPCInputError, match="coordinates"):
        ctrl.step([0.0, 0.0, 0.0], [0.01, 0.0, 0.0], 1.0, [three_d])


def test_alpha_zero_holds_still(ctrl) -> None:  # type: ignore[no-untyped-def]
    res = ctrl.step([0.0, 0.0, 0.0], [0.02, 0.0, 1.0], 0.0)
    assert res.status is MPCStatus.SOLVED
    assert np.allclose(res.u, 0.0, atol=1e-9)
