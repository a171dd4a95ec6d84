"""``components:`` and ``variables:``: what the loader composes, and what it refuses.

The product's semantics is checked against a tick-by-tick reading of the components by hand
(a producer and a consumer that reads its same-tick output), the stepping order against the
declaration order, and every refusal for its place and its words.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from automaton import SpecError, UnsupportedSpecError, compile, loads, shipped
from automaton import expr as ex
from tests.paths import EXAMPLES
from verify.check.checker import check

PIPELINE = """
taskvet: 1
name: pipeline
period: 1
inputs:
  go: {type: bool}
components:
  consumer:
    variables:
      n: {type: int, min: 0, max: LIMIT, initial: 0}
    states:
      waiting: {initial: true}
    on_invalid: waiting
    transitions:
      - {name: take, from: waiting, to: waiting, when: producer.state == full, set: {n: n + 1}}
  producer:
    outputs:
      ready: {type: bool}
    states:
      empty: {initial: true, outputs: {ready: false}}
      full: {outputs: {ready: true}}
    on_invalid: empty
    transitions:
      - {name: fill, from: empty, to: full, when: go}
      - {name: drain, from: full, to: empty, when: true}
properties:
  - {name: counted, invariant: consumer.n <= 3}
"""


def _pipeline(limit: int = 3) -> str:
    return PIPELINE.replace("LIMIT", str(limit))


def test_a_component_that_reads_another_steps_after_it() -> None:
    spec = loads(_pipeline())
    assert [c.name for c in spec.components] == ["producer", "consumer"]
    sup = compile(spec)
    ticks = sup.run([{"t": float(t), "go": g} for t, g in enumerate([True, False, True, True])])
    # The consumer counts on the very tick the producer fills (a same-tick read).
    assert [tk.outputs["producer.state"] for tk in ticks] == ["full", "empty", "full", "empty"]
    assert [tk.outputs["consumer.n"] for tk in ticks] == [1.0, 1.0, 2.0, 2.0]


def test_prev_reads_the_tick_before_and_breaks_the_order() -> None:
    text = _pipeline().replace("producer.state == full", "prev(producer.state) == full")
    sup = compile(loads(text))
    ticks = sup.run([{"t": float(t), "go": True} for t in range(4)])
    assert [tk.outputs["consumer.n"] for tk in ticks] == [0.0, 1.0, 1.0, 2.0]


def test_an_update_out_of_range_is_a_failed_builtin_with_its_run() -> None:
    lengths = []
    for limit in (1, 4):
        got = {r.name: r for r in check(loads(_pipeline(limit=limit))).results}
        result = got["variables_in_range"]
        assert result.status == "fails" and result.counterexample is not None
        assert "out of range" in result.message
        lengths.append(len(result.counterexample.steps))
    assert lengths[1] > lengths[0]  # the shortest run counts past the limit: longer for 4
    # A variable never wraps: the out-of-range place keeps n at its bound.
    assert got["counted"].status == "fails"
    ok = {r.name: r.status for r in check(loads(_pipeline(limit=3))).results}
    assert ok["counted"] == "holds"


def test_a_cycle_of_same_tick_reads_is_refused_naming_it() -> None:
    text = _pipeline().replace("when: go}", "when: go and consumer.n < 2}")
    with pytest.raises(SpecError) as err:
        loads(text, "cycle.yaml")
    assert "consumer -> producer -> consumer" in str(err.value) or \
        "producer -> consumer -> producer" in str(err.value)
    assert "prev(" in str(err.value)


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ("set: {n: n + 1}", "set: {m: 1}", "unknown variable 'm'"),
        ("set: {n: n + 1}", "set: {n: go}", "expected a number"),
        ("{type: int, min: 0, max: 3, initial: 0}", "{type: int, initial: 0}", "needs 'min:'"),
        ("{type: int, min: 0, max: 3, initial: 0}", "{type: int, min: 0, max: 3, initial: 7}",
         "initial must be an integer in [0, 3]"),
        ("    on_invalid: waiting\n", "    choice: any\n    on_invalid: waiting\n",
         "'choice: any' is for environment components"),
        ("producer.state == full", "producer.state == fulll", "fulll"),
    ],
)
def test_component_mistakes_are_located_and_say_what_to_write(
    old: str, new: str, words: str
) -> None:
    text = _pipeline().replace(old, new, 1)
    with pytest.raises(SpecError) as err:
        loads(text, "bad.yaml")
    assert words in str(err.value)
    assert "bad.yaml:" in str(err.value)


def test_an_update_that_reads_an_input_is_refused() -> None:
    text = _pipeline().replace("set: {n: n + 1}", "set: {n: n + 1}", 1).replace(
        "variables:\n      n:", "variables:\n      b: {type: bool, initial: false}\n      n:"
    ).replace("set: {n: n + 1}", "set: {b: go}")
    with pytest.raises(SpecError, match="must be computable from variables"):
        loads(text, "reads.yaml")


def test_an_input_fed_by_a_component_is_no_longer_free() -> None:
    text = _pipeline().replace(
        "inputs:\n  go: {type: bool}\n",
        "inputs:\n  go: {type: bool}\n  loaded: {from: producer.ready}\n",
    ).replace("producer.state == full", "loaded")
    spec = loads(text)
    assert set(spec.inputs) == {"go"} and "loaded" in spec.outputs
    ticks = compile(spec).run([{"t": 0.0, "go": True}, {"t": 1.0, "go": False}])
    assert [tk.outputs["consumer.n"] for tk in ticks] == [1.0, 1.0]


def test_top_level_variables_keep_state_as_written_in_properties() -> None:
    spec = loads((EXAMPLES / "microwave.yaml").read_text(), "microwave.yaml")
    assert len(spec.states) == 7  # the book's seven states, as valuations of four latches
    results = {r.name: r.status for r in check(spec).results}
    assert results["cooking_is_reachable"] == "holds"
    extra = (EXAMPLES / "microwave.yaml").read_text() + (
        "  - {name: always_the_oven, invariant: state == oven}\n"
    )
    assert {r.name: r.status for r in check(loads(extra)).results}["always_the_oven"] == "holds"


def test_a_name_may_have_a_component_first() -> None:
    tree = ex.parse("gate.state == down and train.since > 2")
    assert sorted(ex.names(tree)) == ["down", "gate.state", "train.since"]


PLANT_AND_ARM = """
taskvet: 1
name: plant_and_arm
period: 0.1
inputs:
  go: {type: bool}
  at_goal: {from: plant.at_goal}
components:
  plant:
    environment: true
    choice: any
    outputs:
      at_goal: {type: bool}
    states:
      away: {initial: true, outputs: {at_goal: false}}
      there: {outputs: {at_goal: true}}
    transitions:
      - {name: arrive, from: away, to: there, when: prev(arm.state) == moving}
      - {name: wait, from: away, to: away, when: true}
      - {name: stay, from: there, to: there, when: true}
  arm:
    outputs:
      speed: {type: real, min: 0, max: 1}
    states:
      idle: {initial: true, outputs: {speed: 0}}
      moving: {outputs: {speed: 1}}
      done: {outputs: {speed: 0}}
    on_invalid: idle
    transitions:
      - {name: start, from: idle, to: moving, when: go}
      - {name: stop, from: moving, to: done, when: at_goal}
properties:
  - {name: stops_at_goal, invariant: "arm.state == done -> plant.state == there"}
"""


def test_what_ships_has_no_environment_model_and_reads_its_inputs_from_the_world() -> None:
    spec = loads(PLANT_AND_ARM, "plant_and_arm.yaml")
    assert "plant.choice" in spec.inputs and "at_goal" not in spec.inputs
    robot = shipped(spec)
    assert [c.name for c in robot.components] == ["arm"]
    assert set(robot.inputs) == {"go", "at_goal"} and not robot.feeds
    assert robot.state_names == ("idle", "moving", "done") and not robot.properties
    sup = compile(robot)
    state, states = sup.initial(), []
    for t, sample in enumerate([{"go": True, "at_goal": False}, {"go": False, "at_goal": False},
                                {"go": False, "at_goal": True}]):
        state, tick = sup.step(state, {"t": t / 10, **sample})
        states.append(tick.state)
    # The arm waits for the world's at_goal, which no model advances any more.
    assert states == ["moving", "moving", "done"]
    assert shipped(loads(PIPELINE.replace("LIMIT", "3"), "p.yaml")).states.keys() == \
        loads(PIPELINE.replace("LIMIT", "3"), "p.yaml").states.keys()


def test_a_supervisor_that_reads_a_model_directly_cannot_ship() -> None:
    text = PLANT_AND_ARM.replace("when: at_goal}", "when: plant.state == there}")
    with pytest.raises(UnsupportedSpecError, match=r"component arm reads plant.state in "
                       r"transition stop: plant is an environment model and does not ship"):
        shipped(loads(text, "direct.yaml"))


def test_run_shipped_reads_the_driven_input_from_the_trace(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from verify.cli import main

    spec, trace = tmp_path / "plant_and_arm.yaml", tmp_path / "trace.jsonl"
    spec.write_text(PLANT_AND_ARM)
    trace.write_text('{"t": 0, "go": true, "at_goal": false}\n'
                     '{"t": 0.1, "go": true, "at_goal": true}\n')
    res = CliRunner().invoke(main, ["run", str(spec), str(trace), "--shipped", "--json"])
    assert res.exit_code == 0, res.output
    assert [json.loads(line)["state"] for line in res.output.splitlines()] == ["moving", "done"]
    # Without --shipped the model runs too, and at_goal is its output, not a field.
    res = CliRunner().invoke(main, ["run", str(spec), str(trace), "--json"])
    assert json.loads(res.output.splitlines()[0])["invalid"].endswith(
        "at_goal: unknown field (the inputs are go, plant.choice; annotations start with _)")
