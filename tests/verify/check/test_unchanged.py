"""Specs that name no assumption in a property get the same ``check --json`` as before
properties could (pinned in ``unchanged.json`` by :mod:`tests.verify.check.unchanged_cases`
from the code before; ``seconds`` aside)."""

from __future__ import annotations

import json

import pytest

from tests.verify.check.unchanged_cases import GOLDEN, cases, results

PINNED = json.loads(GOLDEN.read_text())


def test_every_case_is_pinned() -> None:
    assert sorted(PINNED) == sorted(cases())


@pytest.mark.parametrize("name", sorted(PINNED))
def test_same_json_as_pinned(name: str) -> None:
    got = json.loads(json.dumps(results(name, cases()[name]), sort_keys=True))
    assert got == PINNED[name]
