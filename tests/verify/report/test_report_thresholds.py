"""The report's Thresholds section: where the spec's values sit in each verdict region and how
far they are from the nearest boundary, on small specs whose boundaries are known by hand."""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path
from typing import Any

import pytest

from automaton import load
from automaton.analysis import from_ordinal, ordinal
from tests.verify.report.test_report_cli import TINY, taskvet
from verify.report import build_report, validate, write_report
from verify.report._thresholds import thresholds_section
from verify.tune import tune_regions

#: A duration compared with a timer: Move stops once confidence has been low for more than D
#: seconds, so the timer reaches 0.8 s in Move exactly when D >= 0.8.
TIMED = """\
taskvet: 1
name: timed
period: 0.1
parameters: {D: 0.45}
constraints:
  - D > 0
inputs:
  alpha: {type: real, min: 0, max: 1}
outputs:
  speed: {type: real, min: 0, max: 1}
timers:
  low: {while: alpha < 0.5, description: how long confidence has been low}
states:
  Idle: {initial: true, outputs: {speed: 0}}
  Move: {outputs: {speed: alpha}}
  Stop: {final: true, outputs: {speed: 0}}
on_invalid: Stop
transitions:
  - {name: go, from: Idle, to: Move, when: alpha >= 0.5}
  - {name: halt, from: Move, to: Stop, when: low > D}
properties:
  - name: patience_is_short
    invariant: state == Move -> low <= 0.7
"""


def by_name(section: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {r["name"]: r for r in section["results"]}


def test_distances_in_alpha_on_the_tiny_spec() -> None:
    """T = 0.5; moves_only_when_confident holds from T's double at 0.3's on (Move is entered
    and kept only at alpha >= T), so it is 0.5 minus where that double's values begin."""
    section = thresholds_section(load(TINY), recorded=None, box_items=["T=0:1"],
                                 error_model=None)
    assert section["status"] == "run" and section["source"]["kind"] == "computed"
    assert section["parameters"] == {"T": {"value": "0.5", "unit": "alpha"}}
    results = by_name(section)
    moves = results["moves_only_when_confident"]
    start = (Fraction(from_ordinal(ordinal(0.3))) + Fraction(from_ordinal(ordinal(0.3) - 1))) / 2
    assert moves["status"] == "holds"
    assert moves["distances"]["T"]["below"] == float(Fraction(1, 2) - start)
    assert moves["distances"]["T"]["below"] == pytest.approx(0.2, abs=1e-15)
    assert moves["distances"]["T"]["above"] is None  # holds up to the box's end, 0.5 away
    assert moves["distances"]["T"]["box_above"] == 0.5
    assert moves["nearest"] == {"parameter": "T", "direction": "below",
                                "distance": moves["distances"]["T"]["below"], "unit": "alpha"}
    # 0 < T < 1 fails only at the box's ends, both 0.5 away
    constraints = results["parameter_constraints"]
    assert constraints["distances"]["T"] == {"below": 0.5, "above": 0.5, "box_below": 0.5,
                                             "box_above": 0.5}
    assert results["can_stop"]["nearest"] is None


def test_distances_in_seconds_and_on_a_closed_edge(tmp_path: Path) -> None:
    spec_path = tmp_path / "timed.yaml"
    spec_path.write_text(TIMED)
    spec = load(spec_path)
    section = thresholds_section(spec, recorded=None, box_items=["D=0:1"], error_model=None)
    results = by_name(section)
    assert section["parameters"]["D"]["unit"] == "s"
    patience = results["patience_is_short"]
    assert patience["status"] == "holds" and patience["region"] == "D ∈ [0, 0.8)"
    assert patience["distances"]["D"]["above"] == pytest.approx(0.35, abs=1e-15)
    assert patience["distances"]["D"]["below"] is None
    assert results["parameter_constraints"]["distances"]["D"]["below"] == 0.45
    # on a boundary: at D = 0.8 the property fails, and fails from there on
    on_edge = load(spec_path, {"D": "0.8"})
    edge = by_name(thresholds_section(on_edge, recorded=None, box_items=["D=0:1"],
                                      error_model=None))["patience_is_short"]
    assert edge["status"] == "fails" and edge["distances"]["D"]["below"] == 0.0
    assert edge["distances"]["D"]["above"] is None


def _recorded(tmp_path: Path, spec_path: Path, box: dict[str, tuple[str, str]]) -> Path:
    spec = load(spec_path)
    data = tune_regions(spec, {p: (Fraction(lo), Fraction(hi)) for p, (lo, hi)
                               in box.items()}).to_json()
    path = tmp_path / "tune.json"
    path.write_text(json.dumps(data))
    return path


def test_a_recorded_tuning_gives_the_same_section(tmp_path: Path) -> None:
    recorded = _recorded(tmp_path, TINY, {"T": ("0", "1")})
    from_file = thresholds_section(load(TINY), recorded=recorded, box_items=(),
                                   error_model=None)
    computed = thresholds_section(load(TINY), recorded=None, box_items=["T=0:1"],
                                  error_model=None)
    assert from_file["source"]["kind"] == "recorded"
    assert from_file["source"]["file"] == str(recorded)
    assert from_file["results"] == computed["results"]


def _tradeoff() -> dict[str, Any]:
    def setting(t: str, misread: float, ticks: float) -> dict[str, Any]:
        return {"parameters": {"T": t}, "risks": {"motion": misread, "ticks": ticks},
                "holds": {"motion": misread <= 0.05, "ticks": True}}

    settings = [setting("0.3", 0.2, 100.0), setting("0.5", 0.04, 120.0),
                setting("0.7", 0.01, 150.0)]
    return {"grid": {"T": ["0.3", "0.5", "0.7"]},
            "objectives": {"misread": "motion", "time": "ticks"},
            "bounds": {"motion": "<= 0.05", "ticks": "<= 600"}, "settings": settings,
            "front": settings, "recommended": {**settings[1], "margins": {"motion": 0.01}},
            "seconds": 1.0}


def test_the_report_shows_the_section_and_the_trade_off_plot(tmp_path: Path) -> None:
    recorded = _recorded(tmp_path, TINY, {"T": ("0", "1")})
    data = json.loads(recorded.read_text())
    data["tradeoff"] = _tradeoff()
    recorded.write_text(json.dumps(data))
    out = tmp_path / "r"
    report = build_report(load(TINY), out, fuzz_budget=0, mutants=False, tune=str(recorded))
    write_report(report, out)
    assert validate(report) == []
    trade = report["thresholds"]["tradeoff"]
    assert trade["spec_setting"] == 1 and trade["recommended"]["parameters"] == {"T": "0.5"}
    html = (out / "index.html").read_text()
    section = html[html.index('<section id="s9-2">'):html.index('<section id="s10"')]
    assert "moves_only_when_confident" in section and "0.2 / none in the box" in section
    assert "<title>risk against task time</title>" in section and "bound 0.05" in section


def test_without_a_tuning_the_section_says_how_to_get_one(tmp_path: Path) -> None:
    out = tmp_path / "r"
    report = build_report(load(TINY), out, fuzz_budget=0, mutants=False)
    write_report(report, out)
    assert report["thresholds"]["status"] == "not run"
    assert "--tune FILE" in report["thresholds"]["reason"]
    assert "--tune FILE" in (out / "index.html").read_text()


@pytest.mark.parametrize(("edit", "field"), [
    (lambda d: d.pop("box"), "$.box: missing"),
    (lambda d: d["results"][5]["regions"][0].pop("status"),
     "$.results[5].regions[0].status: missing"),
    (lambda d: d["results"][0]["regions"][0]["box"]["T"].__setitem__("lo", "zero"),
     "$.results[0].regions[0].box.T.lo"),
    (lambda d: d["results"][5]["regions"].pop(0),
     "$.results[5].regions: 0 regions contain T="),
    (lambda d: d.__setitem__("sha256", "0" * 64), "$.sha256: the tuning is of a spec"),
    (lambda d: d["box"].__setitem__("T", {"lo": "0.6", "hi": "1"}),
     "$.box.T: the spec's T = 0.5 lies outside"),
    (lambda d: d.__setitem__("tradeoff", {"objectives": {}, "settings": 3}),
     "$.tradeoff.settings: expected the list of settings"),
])
def test_a_bad_tuning_exits_2_naming_file_and_field(tmp_path: Path, edit: Any,
                                                    field: str) -> None:
    recorded = _recorded(tmp_path, TINY, {"T": ("0", "1")})
    data = json.loads(recorded.read_text())
    assert data["results"][5]["name"] == "moves_only_when_confident"
    edit(data)
    recorded.write_text(json.dumps(data))
    res = taskvet("report", str(TINY), "--out", str(tmp_path / "out"), "--tune",
                  str(recorded), "--no-progress")
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(recorded) in lines[0] and field in lines[0], res.stderr
    assert not (tmp_path / "out" / "report.json").exists()


def test_a_missing_tuning_and_a_bad_box_exit_2(tmp_path: Path) -> None:
    missing = tmp_path / "none.json"
    res = taskvet("report", str(TINY), "--out", str(tmp_path / "o"), "--tune", str(missing),
                  "--no-progress")
    assert res.returncode == 2 and f"--tune {missing}: cannot read it" in res.stderr
    res = taskvet("report", str(TINY), "--out", str(tmp_path / "o"), "--tune-param", "X=0:1",
                  "--no-progress")
    assert res.returncode == 2 and "has no parameter 'X'" in res.stderr
    res = taskvet("report", str(TINY), "--out", str(tmp_path / "o"), "--tune", str(missing),
                  "--tune-param", "T=0:1", "--no-progress")
    assert res.returncode == 2 and "not both" in res.stderr


def test_the_sections_render_in_chromium(tmp_path: Path) -> None:
    """The Thresholds section with its trade-off plot and the Risk section's note, in a real
    browser: no error, nothing fetched, every SVG drawn."""
    from tests.verify.report.test_report_chromium import _browse

    recorded = _recorded(tmp_path, TINY, {"T": ("0", "1")})
    data = json.loads(recorded.read_text())
    data["tradeoff"] = _tradeoff()
    recorded.write_text(json.dumps(data))
    out = tmp_path / "r"
    write_report(build_report(load(TINY), out, fuzz_budget=0, mutants=False,
                              tune=str(recorded)), out)
    result = _browse(out / "index.html", tmp_path)
    assert result["errors"] == [] and result["requests"] == []
    assert [m for m in result["console"] if m[0] in ("error", "warning")] == []
    assert len(result["svgs"]) >= 2 and all(w > 0 and h > 0 for w, h in result["svgs"])
