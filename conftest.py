from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# Derandomised: the same examples on every run, so CI is reproducible.
settings.register_profile(
    "taskvet",
    derandomize=True,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile(os.environ.get("TASKVET_HYPOTHESIS_PROFILE", "taskvet"))

ROOT = Path(__file__).resolve().parent


def _import_every_module() -> None:
    """Import all of taskvet's modules before any test runs.

    Hypothesis draws, some of the time, literals found in the source of the local modules
    loaded so far. Loading them all up front makes that pool the same whatever tests are
    selected and in whatever order, so derandomised examples are the same in a full run and
    in a run of one file.
    """
    import contextlib
    import importlib
    import pkgutil

    for package in ("automaton", "verify", "mpc", "perception"):
        module = importlib.import_module(package)
        for info in pkgutil.walk_packages(module.__path__, prefix=f"{package}."):
            if info.name.endswith(".__main__"):
                continue  # running it would start the command line
            # An extra that is not installed: its own tests say so.
            with contextlib.suppress(ImportError):
                importlib.import_module(info.name)


_import_every_module()


@pytest.fixture(autouse=True)
def _run_from_root(monkeypatch: pytest.MonkeyPatch) -> None:
    # Doctests and examples name specs relative to the project root.
    monkeypatch.chdir(ROOT)
