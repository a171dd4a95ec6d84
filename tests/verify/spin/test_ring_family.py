"""Products in SPIN: the scaling benchmark's family (``bench/components_bench.py``) gives the
verdicts its docstring states and SPIN on its one-process-per-component model the same; a
product whose rule is too long for one ``d_step`` is exported with the rule in chunks, which
gives the verdicts and trails of the single ``d_step``."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

from automaton import load, loads
from tests.paths import EXAMPLES, ROOT, TWO_ARMS
from verify.check.checker import check
from verify.logic.properties import parse_assumptions, parse_properties
from verify.spin import exported, render, spin_verdicts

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


def test_a_product_too_large_for_one_d_step_is_checked_by_spin(tmp_path: Path) -> None:
    spec = loads(_bench().ring_spec(4), "ring_4.yaml")  # 448 product transitions
    mine = {r.name: r.status for r in check(spec).results}
    theirs = spin_verdicts(spec, tmp_path, shortest=False)
    assert {v.name: v.status for v in theirs} == {
        k: v for k, v in EXPECTED.items() if k != "last_is_served"  # under an assumption
    }
    assert all(mine[v.name] == v.status for v in theirs)


@pytest.mark.parametrize("name", ["railroad_crossing.yaml", "pedestrian_crossing.yaml"])
def test_a_rule_in_chunks_gives_the_verdicts_and_trails_of_one_d_step(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = load(EXAMPLES / name)
    whole = spin_verdicts(spec, tmp_path / "whole", cflags=("-O0",))
    monkeypatch.setattr(render, "RULE_CHUNK", 7)  # every example's rule is longer
    text = render.to_promela(spec, exported(parse_properties(spec), parse_assumptions(spec)))
    assert text.count("d_step {") > 3 and "nst = " in text
    chunked = spin_verdicts(spec, tmp_path / "chunked", cflags=("-O0",))
    assert chunked == whole


def test_the_two_arm_spec_is_exported_and_spin_agrees(tmp_path: Path) -> None:
    spec = load(TWO_ARMS)
    mine = {r.name: r for r in check(spec).results}
    theirs = spin_verdicts(spec, tmp_path)
    assert len(theirs) == 6
    for v in theirs:
        assert v.status == mine[v.name].status, v.name
        cex = mine[v.name].counterexample
        if cex is not None and v.ticks is not None:
            assert len(cex.steps) <= v.ticks, v.name  # no longer than SPIN's shortest trail
