"""``taskvet tune``: the JSON contract, bad --param input, the plots."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.paths import SPEC
from tests.verify.cli.test_cli import taskvet


@pytest.mark.parametrize(
    ("param", "says"),
    [
        ("T_h=0.3", "write NAME=LO:HI"),
        ("T_hh=0.3:0.9", "did you mean 'T_h'"),
        ("T_h=0.9:0.3", "write T_h=0.3:0.9"),
        ("T_h=low:0.9", "is not a decimal number"),
    ],
)
def test_bad_param_is_one_clear_line_and_exit_2(param: str, says: str) -> None:
    done = taskvet("tune", str(SPEC), "--param", param)
    assert done.returncode == 2
    assert says in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_json_contract_and_plots(tmp_path: Path) -> None:
    out = tmp_path / "tune.json"
    done = taskvet("tune", str(SPEC), "--param", "T_h=0.3:0.99", "--param", "M_tol=1.9:2",
                   "--json", str(out), "--plot", str(tmp_path / "plots"))
    assert done.returncode == 0, done.stderr
    data = json.loads(out.read_text())
    assert {"spec", "sha256", "box", "cells", "seconds", "results"} <= set(data)
    assert data["box"] == {"T_h": {"lo": "0.3", "hi": "0.99"}, "M_tol": {"lo": "1.9", "hi": "2"}}
    assert data["cells"] >= 3
    # M_tol's long timer cells come from folded graphs, counted apart from the checks.
    assert data["widened"]["cells"] > 0 and data["widened"]["graphs"] >= 1
    for result in data["results"]:
        assert {"name", "kind", "regions"} <= set(result)
        for region in result["regions"]:
            assert region["status"] in ("holds", "fails", "vacuous")
            assert set(region["box"]) == {"T_h", "M_tol"}
            for bounds in region["box"].values():
                assert {"lo", "hi", "lo_closed", "hi_closed"} <= set(bounds)
                assert isinstance(bounds["lo_closed"], bool)
            assert region["counterexample"] is None or "steps" in region["counterexample"]
    for name in ("verdicts.svg", "verdicts.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 1000
    again = tmp_path / "again.json"
    taskvet("tune", str(SPEC), "--param", "T_h=0.3:0.99", "--param", "M_tol=1.9:2",
            "--json", str(again))
    first, second = json.loads(out.read_text()), json.loads(again.read_text())
    first.pop("seconds"), second.pop("seconds")
    assert first == second
