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


def _without_local_constants() -> None:
    """Keep Hypothesis from drawing literals found in taskvet's own source.

    Hypothesis draws, some of the time, literals from the source of the local modules loaded
    so far. Derandomised examples then change whenever a literal is added anywhere in the
    package (a tolerance in ``mpc`` changed the traces a ``verify`` test drew) and with the
    set of tests selected. With that pool empty, a test's examples depend only on the test and
    its strategies. This reaches into a private module; if Hypothesis moves it, fail loudly
    here rather than run with examples that drift.
    """
    from hypothesis.internal.conjecture import providers

    if not (hasattr(providers, "_get_local_constants") and hasattr(providers, "Constants")):
        raise RuntimeError(
            "conftest.py: hypothesis.internal.conjecture.providers changed; update "
            "_without_local_constants for this Hypothesis version"
        )
    empty = providers.Constants()
    providers._get_local_constants = lambda: empty


_without_local_constants()


@pytest.fixture(autouse=True)
def _run_from_root(monkeypatch: pytest.MonkeyPatch) -> None:
    # Doctests and examples name specs relative to the project root.
    monkeypatch.chdir(ROOT)
