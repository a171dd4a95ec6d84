"""The distribution: import names resolve here, the core stays light, the layout is right."""

from __future__ import annotations

import importlib
import importlib.metadata as md
import subprocess
import sys
from pathlib import Path

import pytest

from tests.paths import ROOT

PACKAGES = ["automaton", "mpc", "perception", "verify"]


@pytest.mark.parametrize("name", PACKAGES)
def test_import_names_resolve_to_this_distribution(name: str) -> None:
    # Other PyPI projects are called automaton, mpc, perception and verify too.
    module = importlib.import_module(name)
    assert module.__file__ is not None
    assert Path(module.__file__).resolve().is_relative_to(ROOT), module.__file__
    assert "taskvet" in md.packages_distributions().get(name, []), name
    assert (Path(module.__file__).parent / "py.typed").exists()


def test_console_script_is_registered() -> None:
    scripts = {ep.name: ep.value for ep in md.entry_points(group="console_scripts")}
    assert scripts.get("taskvet") == "verify.cli:main_entry"


@pytest.mark.parametrize(
    ("name", "heavy"),
    [
        ("automaton", {"numpy", "torch", "casadi", "pymunk", "fcl", "z3", "matplotlib", "click"}),
        ("mpc", {"torch", "casadi", "pymunk", "fcl", "matplotlib"}),
        ("perception", {"torch", "casadi", "pymunk", "fcl", "matplotlib"}),
    ],
)
def test_imports_stay_light(name: str, heavy: set[str]) -> None:
    code = f"import sys, {name}\nprint(sorted(set({sorted(heavy)!r}) & set(sys.modules)))\n"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]", res.stdout


def test_no_module_shadows_a_dependency() -> None:
    banned = {
        "yaml",
        "fcl",
        "torch",
        "casadi",
        "pymunk",
        "numpy",
        "networkx",
        "hypothesis",
        "click",
        "rich",
        "z3",
        "matplotlib",
        "jinja2",
        "dask",
    }
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            assert path.stem not in banned, path
