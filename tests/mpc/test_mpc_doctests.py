"""Run the examples in the mpc docstrings (the package is outside pytest's doctest paths)."""

from __future__ import annotations

import doctest
import importlib

import pytest

pytest.importorskip("casadi")
pytest.importorskip("fcl")


@pytest.mark.parametrize(
    "module", ["mpc", "mpc._types", "mpc._geometry", "mpc._waypoints", "mpc._controller"]
)
def test_docstring_examples(module: str) -> None:
    mod = importlib.import_module(module)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
    if module in ("mpc", "mpc._geometry", "mpc._waypoints"):
        assert result.attempted > 0
