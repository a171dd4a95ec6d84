"""Mutation adequacy of the bundled property suite, and the mutation operators themselves."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from hypothesis import HealthCheck, given, settings

from automaton import Spec, UnsupportedSpecError, compile, load, loads
from tests.paths import ROOT, SPEC
from tests.specgen import specs
from verify.check.abstraction import Abstraction
from verify.check.checker import abstraction_of, results
from verify.check.evaluator import Evaluator
from verify.check.mutation import mutants, mutation_run

TINY = """\
taskvet: 1
name: tiny
period: 0.5
parameters: {T: 0.5, W: 1.0}
inputs:
  x: {type: real, min: 0, max: 1}
  go: {type: bool, default: false}
timers:
  wait: {while: x < T}
outputs:
  speed: {type: real, min: 0, max: 1}
states:
  Idle: {initial: true, outputs: {speed: 0}}
  Move: {final: true, outputs: {speed: x}}
  Stop: {outputs: {speed: 0}}
on_invalid: Stop
transitions:
  - {name: start, from: Idle, to: Move, when: go and x >= T}
  - {name: stall, from: Move, to: Stop, when: wait > W, reset: [wait]}
  - {name: resume, from: Stop, to: Move, when: go, reset: [wait]}
properties:
  - {name: moves_only_when_sure, invariant: "state == Move and prev(state) == Idle -> x >= T"}
  - {name: stops_when_stalled, invariant: "wait > W -> state != Move"}
"""


def test_operators_on_a_tiny_spec() -> None:
    spec = loads(TINY, "tiny.yaml")
    names = [m.name for m in mutants(spec)]
    assert names[:3] == ["drop_start", "drop_stall", "drop_resume"]
    assert "retarget_start_Stop" in names and "boundary_start_0" in names
    assert "nudge_T_up" in names and "nudge_W_down" in names and "keep_wait_on_stall" in names
    assert "keep_wait_on_resume" in names
    assert not any(n.startswith("swap") for n in names)  # no two transitions share a source
    boundary = next(m for m in mutants(spec) if m.name == "boundary_start_0")
    assert boundary.spec.transitions[0].when_text == "go and x > T"
    # Each mutant is a valid spec that compiles, and differs from the original.
    for m in mutants(spec):
        compile(m.spec)
        assert m.spec.transitions != spec.transitions


def test_tiny_suite_kills_and_misses_what_it_should() -> None:
    run = mutation_run(loads(TINY, "tiny.yaml"))
    assert "boundary_start_0" not in run.killed  # x > T instead of x >= T: still "sure"
    assert "nudge_T_down" in run.killed  # moves when unsure
    assert "drop_stall" in run.killed and "nudge_W_up" in run.killed  # stalls late or never
    assert run.killed_by["drop_resume"] == ("traps",)  # Stop would never reach Move again
    assert "keep_wait_on_resume" in run.killed
    assert 0 < run.score < 1
    assert run.total == len(run.killed) + len(run.survivors) + len(run.equivalent)


ENDS = """\
taskvet: 1
name: ends
period: 0.5
parameters: {W: 1.0}
inputs:
  go: {type: bool, default: false}
timers:
  held: {while: go}
outputs:
  speed: {type: real, min: 0, max: 1}
states:
  Idle: {initial: true, outputs: {speed: 0}}
  Move: {outputs: {speed: 1}}
  Done: {final: true, outputs: {speed: 0}}
on_invalid: Idle
transitions:
  - {name: start, from: Idle, to: Move, when: held > W, reset: [held]}
  - {name: finish, from: Move, to: Done, when: held > W, reset: [held]}
properties:
  - {name: done_stops, invariant: "state == Done -> speed == 0"}
"""


def test_a_mutant_that_changes_only_hidden_timer_counts_is_equivalent() -> None:
    """Keeping held on entering Done changes counts nobody reads again (its graph differs,
    its behaviour does not); keeping it on entering Move shortens the move (a survivor)."""
    for share in (True, False):
        run = mutation_run(loads(ENDS, "ends.yaml"), share=share)
        assert "keep_held_on_finish" in run.equivalent
        assert "keep_held_on_start" in {m.name for m in run.survivors}


def test_bundled_suite_is_adequate() -> None:
    run = mutation_run(load(SPEC))
    assert not run.survivors, [m.name for m in run.survivors]
    # Equivalent: swaps of transitions that can never be enabled together, and resets of held
    # that change nothing: leaving UI (where held is always 0) and entering End (never read
    # again).
    assert run.equivalent and all(
        name.startswith(("swap_", "keep_held_on_ui_")) or name == "keep_held_on_end"
        for name in run.equivalent
    ), run.equivalent
    assert "keep_held_on_end" in run.equivalent
    assert run.score == 1.0
    assert run.total == len(run.killed) + len(run.equivalent)


def test_cli_mutants_json(tmp_path: Path) -> None:
    tiny = tmp_path / "tiny.yaml"
    tiny.write_text(TINY)
    exe = Path(sys.executable).with_name("taskvet")
    res = subprocess.run(
        [str(exe), "check", str(tiny), "--mutants", "--json", "-"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert set(data["mutants"]) >= {"total", "killed", "score", "survivors"}
    m = data["mutants"]
    assert m["total"] == m["killed"] + len(m["survivors"]) + len(m["equivalent"])
    human = subprocess.run(
        [str(exe), "check", str(tiny), "--mutants"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "mutants: " in human.stdout and "boundary_start_0" in human.stdout


def test_workers_and_progress_give_the_same_run() -> None:
    spec = loads(TINY, "tiny.yaml")
    seen: list[tuple[int, int]] = []
    alone = mutation_run(spec, progress=lambda done, total: seen.append((done, total)))
    pooled = mutation_run(spec, workers=2)
    assert pooled.to_json() == alone.to_json()
    total = alone.total
    assert seen == [(k, total) for k in range(total + 1)]


def _same_abstraction(shared: Abstraction, scratch: Abstraction) -> None:
    assert shared.configs == scratch.configs
    assert shared.edges == scratch.edges
    assert shared.parent == scratch.parent
    assert [p.cuts for p in shared.inputs] == [p.cuts for p in scratch.inputs]
    assert all(
        (x == y).all() for x, y in zip(shared.edge_of_class, scratch.edge_of_class, strict=True)
    )


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(specs(abstractable=True, properties=True))
def test_mutants_built_from_the_spec_are_the_mutants_built_from_scratch(spec: Spec) -> None:
    """Sharing the spec's partitions, rows, edges and property values changes nothing: every
    mutant's abstraction is the one built from scratch, and the run (scores, survivors, the
    result that killed each mutant) is the same."""
    try:
        original = abstraction_of(spec)
    except UnsupportedSpecError:
        return
    shared_some = False
    for m in mutants(spec):
        try:
            scratch = abstraction_of(m.spec)
        except UnsupportedSpecError:
            continue
        shared = abstraction_of(m.spec, like=original)
        shared_some |= shared.origin is not None
        _same_abstraction(shared, scratch)
    assert mutation_run(spec).to_json() == mutation_run(spec, share=False).to_json()
    if any(m.name.startswith("retarget") for m in mutants(spec)):
        assert shared_some  # a retargeted transition changes no partition


def test_results_with_shared_values_are_the_results_from_scratch() -> None:
    """Every result of every mutant of the tiny spec (verdict, message, counterexample) is the
    same with the property values taken from the spec's evaluator."""
    spec = loads(TINY, "tiny.yaml")
    original = abstraction_of(spec)
    values = Evaluator(original)
    for m in mutants(spec):
        shared = abstraction_of(m.spec, like=original)
        scratch = abstraction_of(m.spec)
        assert list(results(m.spec, shared, like=values)) == list(results(m.spec, scratch))


def test_bundled_mutants_share_the_spec_s_work() -> None:
    """On the bundled spec every mutant but those that move a cut reuses the partitions, and
    most configurations' edges are copied from the spec's abstraction."""
    spec = load(SPEC)
    original = abstraction_of(spec)
    copied = total = 0
    for m in list(mutants(spec))[::10]:
        a = abstraction_of(m.spec, like=original)
        if m.name.startswith("nudge"):
            continue
        assert a.origin is not None, m.name
        copied += sum(j >= 0 for j in a.origin)
        total += len(a.origin)
    assert copied > total / 2
