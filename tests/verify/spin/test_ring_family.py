"""The scaling benchmark's family (``bench/components_bench.py``): its specs give the
verdicts its docstring states, SPIN on its one-process-per-component model gives the same,
and the flat export's limit is reported as SPIN's own error."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

from automaton import loads
from tests.paths import ROOT
from verify.check.checker import check
from verify.spin import SpinError, spin_verdicts

EXPECTED = {
    "token_guards_crit": "holds",
    "last_is_served": "holds",
    "last_can_enter": "holds",
    "first_never_enters": "fails",
}


def _bench() -> ModuleType:
    path = ROOT / "bench" / "components_bench.py"
    spec = importlib.util.spec_from_file_location("components_bench", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["components_bench"] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("k", [1, 2, 3])
def test_the_family_and_its_per_component_model_agree(k: int, tmp_path: Path) -> None:
    bench = _bench()
    spec = loads(bench.ring_spec(k), f"ring_{k}.yaml")
    assert [c.name for c in spec.components] == ["ring", *(f"c{i}" for i in range(k))]
    mine = {r.name: r.status for r in check(spec).results if r.kind != "builtin"}
    assert mine == EXPECTED
    _, _, theirs, stored = bench.spin_per_component(k, tmp_path)
    assert theirs == EXPECTED and stored > 0


def test_a_product_too_large_for_one_d_step_is_spins_error(tmp_path: Path) -> None:
    spec = loads(_bench().ring_spec(4), "ring_4.yaml")
    with pytest.raises(SpinError, match="d_step sequence too long"):
        spin_verdicts(spec, tmp_path, shortest=False)
