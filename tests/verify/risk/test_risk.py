"""taskvet risk: exact probabilities on the product chain, against closed forms, simulation,
Storm, and the errors that bad input gets."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from automaton import SpecError, loads
from verify.risk import ErrorModel, ErrorModelError, TaskModel, load_error_model, risk_analysis
from verify.risk.analysis import most_likely_path, path_samples
from verify.risk.storm import storm_values

TWO_STATE = """\
taskvet: 1
name: two_state
period: 0.1
parameters: {T_h: 0.5}
inputs:
  action: {type: enum, values: [A01, A02]}
  alpha: {type: real, min: 0, max: 1}
outputs:
  speed: {type: real, min: 0, max: 1}
states:
  Wait: {initial: true, outputs: {speed: 0}}
  Go: {final: true, outputs: {speed: alpha}}
on_invalid: Wait
transitions:
  - {name: go, from: Wait, to: Go, when: action == A02 and alpha >= T_h}
risks:
  - name: misread_go
    probability: F misread
    bound: "<= 0.5"
  - name: misread_go_soon
    probability: F misread
    within: 3 ticks
    bound: "<= 0.5"
  - name: waits_then_goes
    probability: state == Wait U state == Go
    bound: ">= 0.5"
  - name: ticks_before_go
    expected: ticks
    until: state == Go
    bound: "<= 100"
"""


def two_state_model(q: float, e: float) -> ErrorModel:
    """Truth A01 for a geometric time (leaving with q per tick), then A02 for ever; on A01
    the network reads A02 confidently with probability e, on A02 always."""
    # alpha classes: below 0.5, 0.5 itself, above; pairs: (A01, class), then (A02, class)
    on_a01 = np.array([0.0, 0.0, 1 - e, 0.0, 0.0, e])
    on_a02 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    initial = np.stack([on_a01, on_a02])
    transition = np.stack([np.tile(on_a01, (6, 1)), np.tile(on_a02, (6, 1))])
    task = TaskModel(
        phases=(1, 1),
        leave=(q, 1.0),
        next_action=((0.0, 1.0), (0.0, 1.0)),
        arrival={},
        ack=0.0,
        answer=0.0,
    )
    return ErrorModel(
        actions=("A01", "A02"),
        alpha_cuts=(0.5, 0.5000000000000001),
        initial=initial,
        transition=transition,
        counts=np.zeros((2, 6, 6)),
        prior=1.0,
        task=task,
    )


@pytest.mark.parametrize(("q", "e"), [(0.1, 0.02), (0.3, 0.2), (0.05, 0.5)])
def test_two_state_chain_against_its_closed_form(q: float, e: float) -> None:
    spec = loads(TWO_STATE, "two.yaml")
    result = {r.name: r for r in risk_analysis(spec, two_state_model(q, e)).risks}
    stay = (1 - q) * (1 - e)  # no go on a tick, given the truth is still A01 before it
    assert result["misread_go"].value == pytest.approx(e * (1 - q) / (1 - stay), rel=1e-12)
    soon = sum((1 - q) ** k * (1 - e) ** (k - 1) * e for k in range(1, 4))
    assert result["misread_go_soon"].value == pytest.approx(soon, rel=1e-12)
    assert result["waits_then_goes"].value == pytest.approx(1.0, rel=1e-12)
    assert result["ticks_before_go"].value == pytest.approx(stay / (1 - stay), rel=1e-12)


def test_stopping_to_ask_on_a_misreading_is_not_a_misread_move() -> None:
    """A transition that reads the action but enters a state that waits for the surgeon
    is the supervisor asking, not moving: ``misread`` counts neither it nor the answer."""
    import dataclasses

    from automaton import load
    from tests.paths import ASKING

    spec = load(ASKING)
    model = two_state_model(0.1, 0.3)
    model = dataclasses.replace(model, task=dataclasses.replace(model.task, answer=0.5))
    result = {r.name: r for r in risk_analysis(spec, model).risks}
    assert result["misread_move"].value == 0.0
    assert result["asks"].value == pytest.approx(1.0, rel=1e-12)


def test_simulation_agrees_with_the_exact_value() -> None:
    spec = loads(TWO_STATE, "two.yaml")
    result = risk_analysis(spec, two_state_model(0.1, 0.05), smc_runs=20000, seed=7)
    for r in result.risks:
        assert r.smc is not None
        lo, hi = r.smc.interval
        assert lo <= r.value <= hi, (r.name, r.value, r.smc)


def test_the_most_likely_misread_run_replays() -> None:
    from automaton import compile

    spec = loads(TWO_STATE, "two.yaml")
    result = risk_analysis(spec, two_state_model(0.1, 0.4))
    risk = next(r.risk for r in result.risks if r.name == "misread_go")
    assert risk is not None
    index = {t: k for k, t in enumerate(result.product.atoms)}
    path = most_likely_path(result.product, risk, index)
    assert path is not None
    samples = path_samples(result.product, path, 0.1)
    ticks = compile(spec).run(samples)
    assert ticks[-1].state == "Go" and samples[-1]["_truth"] == "A01"
    assert samples[-1]["action"] == "A02" and samples[-1]["alpha"] >= 0.5


def test_storm_agrees(tmp_path: Path) -> None:
    pytest.importorskip("stormpy", reason="stormpy is a test dependency")
    from verify.risk import export_prism

    spec = loads(TWO_STATE, "two.yaml")
    result = risk_analysis(spec, two_state_model(0.2, 0.1))
    model_path, props_path = export_prism(result.product, result.risks, tmp_path / "two")
    values = storm_values(model_path, props_path)
    for storm, r in zip(values, result.risks, strict=True):
        assert storm == pytest.approx(r.value, rel=1e-9), r.name


@pytest.mark.parametrize(
    ("risk", "message"),
    [
        ("{name: r, probability: F misreed, bound: '<= 1'}", "misreed"),
        ("{name: r, probability: X misread, bound: '<= 1'}", "write the formula as"),
        ("{name: r, probability: F misread, bound: 'small'}", "a bound such as"),
        ("{name: r, expected: hours, until: true, bound: '<= 1'}", "expected takes one of"),
        ("{name: r, probability: F misread, within: 0.15 s, bound: '<= 1'}", "whole number"),
    ],
)
def test_bad_risks_are_spec_errors_at_their_place(risk: str, message: str) -> None:
    from verify.risk import parse_risks

    text = TWO_STATE.split("risks:")[0] + f"risks:\n  - {risk}\n"
    with pytest.raises(SpecError) as info:
        parse_risks(loads(text, "bad.yaml"), ("A01", "A02"))
    assert message in str(info.value)
    assert "bad.yaml:" in str(info.value)


def _refused(path: Path, data: dict[str, Any], match: str) -> None:
    path.write_text(json.dumps(data))
    with pytest.raises(ErrorModelError, match=match):
        load_error_model(path)


def test_a_malformed_error_model_names_the_field(tmp_path: Path) -> None:
    path = tmp_path / "em.json"
    model = two_state_model(0.1, 0.1)
    model.save(path)
    assert load_error_model(path).alpha_cuts == (0.5, 0.5000000000000001)
    data = json.loads(path.read_text())
    data["task"]["ack"] = 2
    _refused(path, data, r"\$\.task\.ack")
    data["task"]["ack"] = 0.1
    data["transition"][0][0][1] = 0.5
    _refused(path, data, r"\$\.transition\[0\]\[0\] sums to")
    path.write_text("{not json")
    with pytest.raises(ErrorModelError, match="not a JSON error model"):
        load_error_model(path)


def test_the_command_line(tmp_path: Path) -> None:
    from verify.cli import entry

    spec = tmp_path / "two.yaml"
    spec.write_text(TWO_STATE)
    model = tmp_path / "em.json"
    two_state_model(0.1, 0.02).save(model)
    out = tmp_path / "risk.json"
    base = tmp_path / "pp"
    code = entry(["risk", str(spec), "--error-model", str(model), "--json", str(out),
                  "--export-prism", str(base)])
    assert code == 0
    data = json.loads(out.read_text())
    assert set(data) >= {"spec", "sha256", "error_model", "model", "seconds", "risks"}
    assert set(data["error_model"]) == {"path", "sha256"}
    assert {r["name"] for r in data["risks"]} == {
        "misread_go", "misread_go_soon", "waits_then_goes", "ticks_before_go"
    }
    for r in data["risks"]:
        assert set(r) >= {"name", "kind", "value", "bound", "holds", "smc"}
    assert base.with_suffix(".prism").exists() and base.with_suffix(".props").exists()
    # a tighter bound is exceeded: exit 1 and the most likely run to the event, replayable
    tight = 'bound: "<= 1e-6"\n  - name: misread_go_soon'
    spec.write_text(TWO_STATE.replace('bound: "<= 0.5"\n  - name: misread_go_soon', tight))
    traces = tmp_path / "traces"
    code = entry(["risk", str(spec), "--error-model", str(model), "--trace-dir", str(traces)])
    assert code == 1
    assert entry(["run", str(spec), str(traces / "misread_go.jsonl")]) == 0
    # without --trace-dir the JSON carries the same run, for the exceeded risk only
    assert entry(["risk", str(spec), "--error-model", str(model), "--json", str(out)]) == 1
    runs = {r["name"]: r.get("most_likely_run") for r in json.loads(out.read_text())["risks"]}
    written = [json.loads(line) for line in (traces / "misread_go.jsonl").read_text().splitlines()]
    assert runs["misread_go"] == written
    assert all(run is None for name, run in runs.items() if name != "misread_go")
    # bad input: exit 2
    (tmp_path / "bad.json").write_text("{}")
    assert entry(["risk", str(spec), "--error-model", str(tmp_path / "bad.json")]) == 2


def test_storm_agrees_on_the_bundled_spec(tmp_path: Path) -> None:
    """The bundled product (thousands of states, near-closed classes where the supervisor
    waits on a reading the network rarely gives) solved by Storm's direct elimination."""
    pytest.importorskip("stormpy", reason="stormpy is a test dependency")
    from automaton import load
    from verify.risk import export_prism

    result = risk_analysis(load("specs/pick_and_place.yaml"),
                           load_error_model("models/tifc_error_model.json"))
    assert result.product.n_states > 1000
    model_path, props_path = export_prism(result.product, result.risks, tmp_path / "bundled")
    values = storm_values(model_path, props_path)
    for storm, r in zip(values, result.risks, strict=True):
        assert storm == pytest.approx(r.value, rel=1e-9), r.name


@pytest.mark.parametrize("path", ["models/tifc_error_model.json",
                                  "models/vision/EdSkResNet_error_model.json"])
def test_the_bundled_spec_with_the_shipped_error_model(path: str) -> None:
    """Each shipped model (the kinematic network's, the vision network's) has the segment-end
    countdown of the default fit, resolves the bundled spec's alpha comparisons, every risk
    has a value, and a simulation of the same chain agrees with each."""
    from automaton import load
    from verify.risk.fit import ENDING

    spec = load("specs/pick_and_place.yaml")
    model = load_error_model(path)
    assert model.ending == model.task.ending == ENDING
    result = risk_analysis(spec, model, smc_runs=4000, seed=0)
    assert {r.name for r in result.risks} == {
        "misread_motion",
        "grasp_while_not_handed_over",
        "end_without_ui",
        "ui_requests_per_task",
        "task_ticks",
    }
    for r in result.risks:
        assert np.isfinite(r.value) and r.value >= 0
        if r.kind == "probability":
            assert r.value <= 1
        assert r.smc is not None
        lo, hi = r.smc.interval
        assert lo - 1e-9 <= r.value <= hi + 1e-9, (r.name, r.value, r.smc)


def countdown_model(q: float, e_body: float, e_end: float) -> ErrorModel:
    """Truth A01 for a geometric body (leaving with q per tick) then one countdown tick, then
    A02 for ever; the network reads A02 confidently with probability e_body in A01's body and
    e_end on its last tick (it anticipates), always on A02."""
    def reads(e: float) -> np.ndarray:
        return np.array([0.0, 0.0, 1 - e, 0.0, 0.0, e])

    on_a02 = reads(1.0)
    base = two_state_model(q, e_body)
    ending = np.stack([np.tile(reads(e_end), (6, 1))[None], np.tile(on_a02, (6, 1))[None]])
    task = TaskModel(phases=(1, 1), leave=(q, 1.0), next_action=base.task.next_action,
                     arrival={}, ack=0.0, answer=0.0, ending=1, short=((0.0,), (0.0,)))
    return ErrorModel(actions=base.actions, alpha_cuts=base.alpha_cuts, initial=base.initial,
                      transition=base.transition, counts=base.counts, prior=1.0, task=task,
                      ending_transition=ending, ending_counts=np.zeros((2, 1, 6, 6)))


@pytest.mark.parametrize(("q", "e_body", "e_end"), [(0.1, 0.0, 0.6), (0.3, 0.05, 0.2)])
def test_a_countdown_tick_against_its_closed_form(q: float, e_body: float, e_end: float) -> None:
    """A misreading on the segment's last tick counts once per segment, not once per tick."""
    spec = loads(TWO_STATE, "two.yaml")
    result = {r.name: r for r in risk_analysis(spec, countdown_model(q, e_body, e_end)).risks}
    stay = (1 - q) * (1 - e_body)  # a tick still in the body, without a go
    # the first tick reads from the start row (e_body), whichever tick the truth is on
    after = ((1 - q) * e_body + q * e_end) / (1 - stay)
    assert result["misread_go"].value == pytest.approx(e_body + stay * after, rel=1e-12)
    # ticks before the go: from the body, a countdown tick without a go costs one more tick
    body = (stay + q * (1 - e_end)) / (1 - stay)
    ticks = stay * (1 + body) + q * (1 - e_body)
    assert result["ticks_before_go"].value == pytest.approx(ticks, rel=1e-12)


def test_ticks_to_go_counts_down_to_each_segment_end() -> None:
    from verify.risk.errormodel import ticks_to_go

    assert ticks_to_go([0, 0, 0, 1, 1, 2]) == [3, 2, 1, 2, 1, 0]
    assert ticks_to_go([4]) == [0]


def test_the_fit_gives_anticipation_to_the_countdown_not_the_body() -> None:
    """A network that reads the next action on the last two ticks of every segment: with a
    countdown of two ticks the body rows never read it; without, they do."""
    from verify.risk.errormodel import Stream, fit_error_model, fit_task_model

    truth = (0,) * 10 + (1,) * 10
    read = (0,) * 8 + (1,) * 12
    streams = [Stream(u, 0, truth, read, (0.9,) * 20) for u in range(3)]
    cuts = (0.5, 0.5000000000000001)
    hi = 2  # alpha class above the cut

    def fit(ending: int) -> ErrorModel:
        task = fit_task_model([truth] * 3, 2, arrival={}, ack=0.0, answer=0.0, ending=ending)
        return fit_error_model(streams, actions=("A01", "A02"), alpha_cuts=cuts, task=task,
                               ending=ending, n_boot=10)

    plain, counted = fit(0), fit(2)
    a01_a02 = 1 * 3 + hi
    assert plain.counts[0, :, a01_a02].sum() == 2 * 3  # the anticipation lands in the body
    assert counted.counts[0, :, a01_a02].sum() == 0
    assert counted.ending_counts is not None and counted.ending_transition is not None
    assert counted.ending_counts[0, :, :, a01_a02].sum() == 2 * 3
    assert counted.ending_transition[0, 0, a01_a02, a01_a02] > 0.7  # tau = 1 after tau = 2
    assert counted.task.phases[0] >= 1 and counted.task.short == ((0.0, 0.0), (0.0, 0.0))
    with pytest.raises(ErrorModelError, match="ending window"):
        fit_error_model(streams, actions=("A01", "A02"), alpha_cuts=cuts,
                        task=counted.task, ending=1)


def test_a_countdown_model_round_trips_and_a_mismatch_names_the_field(tmp_path: Path) -> None:
    path = tmp_path / "em.json"
    model = countdown_model(0.2, 0.05, 0.5)
    model.save(path)
    again = load_error_model(path)
    assert again.ending == 1 and again.task.short == ((0.0,), (0.0,))
    assert again.ending_transition is not None
    assert np.array_equal(again.ending_transition, model.ending_transition)
    data = json.loads(path.read_text())
    data["task"]["ending"] = 2
    _refused(path, data, r"\$\.task\.ending is 2")
    data["task"]["ending"] = 1
    del data["ending_counts"]
    _refused(path, data, "ending_counts")


def test_the_fit_command_states_the_countdown_it_uses(capsys: pytest.CaptureFixture[str]) -> None:
    from verify.cli import entry
    from verify.risk.fit import ENDING

    assert entry(["risk", "fit", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert f"0: none. [default: {ENDING}]" in text
