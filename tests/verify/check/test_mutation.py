"""Mutation adequacy of the bundled property suite, and the mutation operators themselves."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings

from automaton import Spec, UnsupportedSpecError, compile, load, loads
from tests.paths import ROOT, SPEC
from tests.specgen import specs
from verify.check.abstraction import Abstraction, Edge
from verify.check.checker import abstraction_of, check, results
from verify.check.evaluator import Evaluator
from verify.check.mutation import _judge, _Original, mutants, mutation_run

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


def _same_reachable(laid: Abstraction, scratch: Abstraction) -> None:
    """What a run of the patched graph reaches is the graph built from scratch, up to the
    numbering of configurations and transitions."""
    assert laid.patch is not None
    live = laid.live()
    assert sorted(laid.configs[i] for i in live) == sorted(scratch.configs)
    assert laid.configs[0] == scratch.configs[0]
    index = {c: k for k, c in enumerate(scratch.configs)}
    here = [t.name for t in scratch.sup.spec.transitions]
    under = [t.name for t in laid.patch.like.sup.spec.transitions]
    for i in live:
        names = under if laid.origin is not None and laid.origin[i] >= 0 else here
        mine = [_seen(e, laid, names) for e in laid.edges[i]]
        theirs = [_seen(e, scratch, here) for e in scratch.edges[index[laid.configs[i]]]]
        assert mine == theirs
        # The checks' summaries of a configuration are those of its edges here.
        assert {here[t] for t in laid.fired(i) if t >= 0} == {n for _, _, n, _ in mine if n}
        assert [laid.configs[j] for j, _ in laid.targets(i)] == list(
            dict.fromkeys(c for _, c, _, _ in mine)
        )
    assert laid.parent[0] == (-1, -1)
    for i in live[1:]:  # every reachable configuration has a path from the initial one
        assert laid.path_to(i)[-1][1].target == i


def _seen(e: Edge, a: Abstraction, names: list[str]) -> tuple[Any, ...]:
    taken = names[e.transition] if e.transition >= 0 else None
    return (e.cls, a.configs[e.target], taken, e.outputs)


def _verdicts(spec: Spec, a: Abstraction, like: Evaluator | None = None) -> list[tuple[str, str]]:
    return [(r.name, r.status) for r in results(spec, a, like=like)]


def test_patched_mutants_of_the_tiny_spec_are_their_graphs_built_from_scratch() -> None:
    spec = loads(TINY, "tiny.yaml")
    original = abstraction_of(spec)
    values = Evaluator(original)
    laid_some = False
    for m in mutants(spec):
        scratch = abstraction_of(m.spec)
        laid = abstraction_of(m.spec, like=original, patch=True)
        if laid.patch is None:  # other cuts: built from scratch
            _same_abstraction(laid, scratch)
            continue
        laid_some = True
        _same_reachable(laid, scratch)
        assert _verdicts(m.spec, laid, values) == _verdicts(m.spec, scratch), m.name
    assert laid_some


def _same_judgements(spec: Spec, every: int) -> None:
    """Every ``every``-th mutant of ``spec`` judged on its patched graph and from scratch:
    the same verdict and the same result killing it."""
    base = _judged_spec(spec)
    shared, scratch = _Original(spec, share=True), _Original(spec, share=False)
    kinds = set()
    for m in list(mutants(spec))[::every]:
        assert _judge(m, base, shared) == _judge(m, base, scratch), m.name
        kinds.add(m.name.split("_")[0])
    assert {"drop", "retarget", "boundary", "keep"} <= kinds


def _judged_spec(spec: Spec) -> dict[str, str]:
    return {r.name: r.status for r in check(spec).results}


def test_bundled_mutants_judged_on_patched_graphs_as_from_scratch() -> None:
    _same_judgements(load(SPEC), 7)


def test_mutants_of_a_mutated_bundled_spec_judged_as_from_scratch() -> None:
    """A spec some of whose checks fail (the bundled one with the ack retargeted): what a
    mutant breaks is judged against what holds on it."""
    spec = next(m.spec for m in mutants(load(SPEC)) if m.name == "retarget_ack_error_GTT")
    assert not check(spec).ok
    _same_judgements(spec, 9)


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
        laid = abstraction_of(m.spec, like=original, patch=True)
        if laid.patch is not None:
            _same_reachable(laid, scratch)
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
