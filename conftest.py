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


@pytest.fixture(autouse=True)
def _run_from_root(monkeypatch: pytest.MonkeyPatch) -> None:
    # Doctests and examples name specs relative to the project root.
    monkeypatch.chdir(ROOT)
