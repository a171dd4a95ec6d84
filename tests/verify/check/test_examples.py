"""The shipped examples of composed specs give the verdicts the literature gives them, and
SPIN, on their Promela export, gives the same verdicts as ``taskvet check``.

Each example is a closed model (its only inputs are its environment's choices), so its
properties assume ``no_sensor``: every sample is one of the model's moves. SPIN gives the
literature's verdicts on the export with its assumptions (``with_assumptions``), and, on the
default export (no property under an assumption), the verdicts taskvet gives each example
without them (invalid samples included), where both tools judge the same runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from automaton import Spec, compile, load, loads
from tests.paths import EXAMPLES
from verify.check.checker import check
from verify.spin import spin_verdicts

LITERATURE = {
    # Clarke, Grumberg and Peled, Model Checking (1999), the microwave oven of Sect. 4.1.
    "microwave.yaml": {
        "start_leads_to_heat_unfair": "fails",
        "start_leads_to_heat_fair": "holds",
        "heat_only_with_the_door_closed": "holds",
        "no_heat_after_an_error": "holds",
        "cooking_is_reachable": "holds",
    },
    "pedestrian_crossing.yaml": {
        "cars_stop_for_walkers": "holds",
        "minimum_green": "holds",
        "a_press_is_served": "holds",
        "served_within_7s": "holds",
        "served_within_6s": "fails",
        "no_walk_without_a_press": "holds",
        "walking_reachable": "holds",
    },
    # UPPAAL's train-gate with one train: safety and liveness hold.
    "railroad_crossing.yaml": {
        "train_inside_only_with_the_gate_down": "holds",
        "gate_down_only_when_lowered": "holds",
        "gate_opens_again": "holds",
        "the_train_passes": "holds",
        "the_gate_is_down_within_1s": "holds",
        "gate_always_up_again_at_once": "fails",
        "train_can_pass": "holds",
        "all_clear_at_the_start": "holds",  # the initial configuration (include_initial)
    },
}


def _verdicts(spec: Spec) -> dict[str, str]:
    return {r.name: r.status for r in check(spec).results}


@pytest.mark.parametrize("name", sorted(LITERATURE))
def test_the_example_gives_the_literatures_verdicts(name: str) -> None:
    got = _verdicts(load(EXAMPLES / name))
    assert {k: got[k] for k in LITERATURE[name]} == LITERATURE[name]
    builtins = {k: v for k, v in got.items() if k not in LITERATURE[name]}
    assert builtins["unreachable_states"] == "holds"  # every component's every state is used
    assert builtins["dead_transitions"] == "holds"


def test_the_railroad_crossing_is_three_components_in_the_order_of_their_reads() -> None:
    spec = load(EXAMPLES / "railroad_crossing.yaml")
    assert [c.name for c in spec.components] == ["train", "controller", "gate"]
    assert [c.environment for c in spec.components] == [True, False, True]
    assert set(spec.inputs) == {"train.choice", "gate.choice"}  # the models' choices only
    assert {"train.state", "gate.state", "controller.lower"} <= set(spec.outputs)


def _without_assumptions(path: Path) -> Spec:
    raw = yaml.safe_load(path.read_text())
    raw.pop("assumptions", None)
    for p in raw.get("properties", []):
        p.pop("assumptions", None)
    return loads(yaml.safe_dump(raw, sort_keys=False), str(path))


@pytest.mark.parametrize("name", sorted(LITERATURE))
def test_spin_agrees_on_the_examples_export(name: str, tmp_path: Path) -> None:
    spec = _without_assumptions(EXAMPLES / name)
    mine = _verdicts(spec)
    theirs = {v.name: v.status for v in spin_verdicts(spec, tmp_path, cflags=("-O0",))}
    assert len(theirs) >= 5  # leads_to included: nothing is left out for want of a form
    assert theirs == {k: mine[k] for k in theirs}


@pytest.mark.parametrize("name", sorted(LITERATURE))
def test_run_batch_steps_the_product_as_step_does(name: str) -> None:
    spec = load(EXAMPLES / name)
    sup = compile(spec)
    rng = np.random.default_rng(7)
    enums = {k: i.domain.values for k, i in spec.inputs.items()}  # the models' choices
    codes = {k: rng.integers(0, len(v), size=(5, 40)) for k, v in enums.items()}
    batch = sup.run_batch(codes)
    for row in range(5):
        state, states = sup.initial(), []
        for t in range(40):
            sample = {k: enums[k][int(codes[k][row, t])] for k in enums}
            state, tick = sup.step(state, {"t": t * float(spec.period), **sample})
            states.append(spec.state_names.index(tick.state))
        assert batch[row].tolist() == states


@pytest.mark.parametrize("name", sorted(LITERATURE))
def test_spin_gives_the_literatures_verdicts_under_the_assumptions(
    name: str, tmp_path: Path
) -> None:
    spec = load(EXAMPLES / name)
    theirs = spin_verdicts(spec, tmp_path, cflags=("-O0",), with_assumptions=True)
    initial = {"all_clear_at_the_start"}  # the initial configuration: taskvet's alone
    assert {v.name: v.status for v in theirs} == {
        k: v for k, v in LITERATURE[name].items() if k not in initial
    }

