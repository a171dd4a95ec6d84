"""taskvet check: the bundled suite holds, each property catches its broken rule, and every
counterexample replays."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import pytest

from automaton import SpecError, compile, load, loads
from tests.paths import ROOT, SPEC
from verify.check.checker import Report, check

TEXT = SPEC.read_text()


def run_check(text: str) -> Report:
    return check(loads(text, "mutant.yaml"))


def assert_replays(report: Report) -> None:
    """Every counterexample and witness replays through step to the same states."""
    sup = compile(report.spec)
    for r in report.results:
        if r.counterexample is None:
            continue
        ticks = sup.run(r.counterexample.samples)
        assert [t.state for t in ticks] == [s["state"] for s in r.counterexample.steps]
        assert [t.outputs for t in ticks] == [s["outputs"] for s in r.counterexample.steps]


def test_bundled_suite_holds() -> None:
    report = check(load(SPEC))
    assert report.ok, [(r.name, r.status, r.message) for r in report.results]
    kinds = {r.kind for r in report.results}
    assert {"builtin", "invariant", "reachable", "response", "precedence"} <= kinds
    assert report.configurations > 0 and report.edges > report.configurations
    assert_replays(report)


MUTANTS = [
    ("when: alpha <= T_l", "when: alpha < T_l", {"low_confidence_stops", "error_on_the_same_tick"}),
    (
        "to: G, when: held >= T_conf and at_goal,",
        "to: G, when: held >= T_conf,",
        {"grasp_only_at_the_ring"},
    ),
    (
        "to: R, when: held >= T_conf and at_goal,",
        "to: R, when: held >= T_conf,",
        {"release_only_at_the_target"},
    ),
    ("when: band > M_tol", "when: band >= M_tol", {"ui_only_on_timeout_or_ack"}),
    (
        "outputs: {goal: ring, gripper: open, speed: alpha}",
        "outputs: {goal: ring, gripper: open, speed: 1}",
        {"speed_within_confidence"},
    ),
    (
        "outputs: {goal: ring, gripper: closed, speed: 0}",
        "outputs: {goal: ring, gripper: closed, speed: 0.05}",
        {"still_outside_motion_states"},
    ),
    (
        "{name: go_to_target, from: G,",
        "{name: go_to_target, from: [G, GTR],",
        {"autonomous_steps_in_order"},
    ),
    (
        "{name: end, from: R,",
        "{name: end, from: [R, GTT],",
        {"release_before_autonomous_end", "autonomous_steps_in_order"},
    ),
    ("    except: [ERR, UI]\n", "    except: [ERR, UI, GTT]\n", {"uncertainty_asks_the_surgeon"}),
    (
        "  - {name: ui_end, from: UI, to: End, when: user == A08, reset: [band, held]}\n",
        "",
        set(),
    ),  # still reachable autonomously: nothing breaks
    ("{name: end, from: R, to: End,", "{name: end, from: R, to: R,", set()),
]


@pytest.mark.parametrize(("old", "new", "failing"), MUTANTS)
def test_each_property_fails_where_its_rule_is_broken(
    old: str, new: str, failing: set[str]
) -> None:
    assert old in TEXT, old
    report = run_check(TEXT.replace(old, new, 1))
    failed = {r.name for r in report.results if r.status != "holds"}
    assert failing <= failed, (failing, failed)
    for r in report.results:
        if r.status == "fails" and r.kind != "reachable":
            assert r.counterexample is not None
    assert_replays(report)


def test_end_unreachable_is_reported() -> None:
    text = TEXT.replace(
        "  - {name: ui_end, from: UI, to: End, when: user == A08, reset: [band, held]}\n", ""
    ).replace("{name: end, from: R, to: End,", "{name: end, from: R, to: R,")
    report = run_check(text)
    status = {r.name: (r.status, r.message) for r in report.results}
    assert status["end_reachable"][0] == "fails"
    assert status["unreachable_states"][0] == "fails" and "End" in status["unreachable_states"][1]
    assert status["traps"][0] == "fails"


def test_reachable_avoiding_finds_the_autonomous_completion() -> None:
    report = check(load(SPEC))
    by_name = {r.name: r for r in report.results}
    anyway, alone = by_name["end_reachable"], by_name["autonomous_end_reachable"]
    assert anyway.counterexample is not None and alone.counterexample is not None
    assert "UI" in [s["state"] for s in anyway.counterexample.steps]  # the surgeon's A08
    states = [s["state"] for s in alone.counterexample.steps]
    visited = [k for k, _ in itertools.groupby(states) if k != "I"]  # each reading held
    assert alone.status == "holds" and visited == ["GTR", "G", "GTT", "R", "End"]
    assert_replays(report)


def test_reachable_avoiding_fails_when_every_way_passes_through_it() -> None:
    # without the autonomous end, End is only the surgeon's command in UI
    text = TEXT.replace("{name: end, from: R, to: End,", "{name: end, from: R, to: R,")
    status = {r.name: r for r in run_check(text).results}
    assert status["end_reachable"].status == "holds"
    alone = status["autonomous_end_reachable"]
    assert alone.status == "fails" and alone.counterexample is None
    assert "without passing through 'avoiding'" in alone.message


def test_reachable_avoiding_counts_only_earlier_ticks() -> None:
    # the target tick itself may satisfy 'avoiding'; a tick before it may not
    text = TEXT.replace(
        "  - name: end_reachable\n",
        "  - name: ui_without_err\n"
        "    reachable: {target: state == UI, avoiding: state == UI or state == ERR}\n"
        "  - name: end_reachable\n",
    )
    r = next(r for r in run_check(text).results if r.name == "ui_without_err")
    assert r.status == "holds" and r.counterexample is not None
    states = [s["state"] for s in r.counterexample.steps]
    assert states[-1] == "UI" and "ERR" not in states and states.count("UI") == 1


def test_dead_transitions_are_explained() -> None:
    text = TEXT.replace(
        "  - {name: go_to_ring,",
        "  - {name: never, from: I, to: G, when: alpha > 1}\n"
        "  - {name: shadowed, from: I, to: G, when: alpha <= 0.1}\n"
        "  - {name: go_to_ring,",
    )
    report = run_check(text)
    dead = next(r for r in report.results if r.name == "dead_transitions")
    assert dead.status == "fails"
    assert "never (" in dead.message and "its guard can never hold" in dead.message
    assert "shadowed (" in dead.message and "shadowed" in dead.message.split("shadowed (")[1]


def test_vacuous_response() -> None:
    text = TEXT.replace(
        "  - name: end_reachable",
        "  - name: impossible_trigger\n"
        "    response: {if: alpha > 1, then: state == ERR, within: 3 ticks}\n"
        "  - name: end_reachable",
    )
    report = run_check(text)
    r = next(r for r in report.results if r.name == "impossible_trigger")
    assert r.status == "vacuous" and not report.ok


def test_bounded_response_in_seconds() -> None:
    text = TEXT.replace(
        "  - name: end_reachable",
        "  - name: band_ends_in_ui\n"
        '    response: {if: T_l < alpha < T_h, then: "state in [UI, ERR]", within: "2.0 s"}\n'
        "  - name: band_ends_in_ui_slowly\n"
        '    response: {if: T_l < alpha < T_h, then: "state in [UI, ERR]", within: 21 ticks}\n'
        "  - name: end_reachable",
    )
    report = run_check(text)
    status = {r.name: r for r in report.results}
    # 20 ticks after the first band sample is the 21st band sample: UI exactly then.
    assert status["band_ends_in_ui"].status == "fails"  # leaving the band breaks the chain
    cex = status["band_ends_in_ui"].counterexample
    assert cex is not None and len(cex.steps) == 21
    assert_replays(report)


@pytest.mark.parametrize(
    ("prop", "message"),
    [
        ("invariant: alpah <= T_l", "unknown name 'alpah'; did you mean 'alpha'?"),
        ("invariant: speed + 1", "expected a boolean, got a number"),
        ("invariant: state == Done", "'Done' is not a value of state"),
        ("invariant: prev(alpha) > 0", "prev() takes the name of the state, an output or a timer"),
        (
            "response: {if: alpha > 0.5, then: speed > 0, within: 2.15 s}",
            "is not a whole number of 0.1 s ticks",
        ),
        (
            "response: {if: alpha > 0.5, then: speed > 0, within: soon}",
            "within must be a number of ticks",
        ),
        ("response: {if: alpha > 0.5, then: speed > 0}", "response needs 'within"),
        ("precedence: {before: alpha > 0.5}", "needs 'then'"),
        ("reachable: state == End\n    invariant: speed <= 1", "exactly one kind"),
        ("reachable: state == End\n    requirement: R9", "unknown requirement 'R9'"),
        ("reachable: {avoiding: state == UI}", "reachable of broken needs 'target'"),
        ("reachable: {target: state == End, around: state == UI}",
         "unknown key 'around' in reachable"),
        ("reachable: {target: state == End, avoiding: state == Nowhere}",
         "'Nowhere' is not a value of state"),
    ],
)
def test_property_errors_are_located(prop: str, message: str) -> None:
    text = TEXT.replace(
        "  - name: end_reachable\n    description: the task can be completed\n"
        "    reachable: state == End",
        f"  - name: broken\n    {prop}",
    )
    assert text != TEXT
    with pytest.raises(SpecError) as info:
        run_check(text)
    msgs = [str(p) for p in info.value.problems]
    assert any(message in m for m in msgs), msgs
    line = text.splitlines().index("  - name: broken") + 1
    assert all(m.startswith("mutant.yaml:") for m in msgs)
    assert any(int(m.split(":")[1]) >= line for m in msgs)
    if prop.startswith("reachable: {"):
        assert len(msgs) == 1  # one problem per mistake


def taskvet(*args: str) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("taskvet")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_cli_check_exit_codes_json_and_replayable_cex(tmp_path: Path) -> None:
    res = taskvet("check", str(SPEC), "--json", str(tmp_path / "ok.json"))
    assert res.returncode == 0, res.stdout + res.stderr
    data = json.loads((tmp_path / "ok.json").read_text())
    assert set(data) >= {"spec", "sha256", "model", "seconds", "results"}
    assert set(data["model"]) == {"configurations", "edges"}
    for r in data["results"]:
        assert {"name", "kind", "status", "assumptions", "counterexample"} <= set(r)
        assert r["status"] in ("holds", "fails", "vacuous")

    broken = tmp_path / "broken.yaml"
    broken.write_text(
        TEXT.replace(
            "to: G, when: held >= T_conf and at_goal,",
            "to: G, when: held >= T_conf,",
        )
    )
    cex_dir = tmp_path / "cex"
    res = taskvet("check", str(broken), "--cex-dir", str(cex_dir), "--json", "-")
    assert res.returncode == 1
    data = json.loads(res.stdout)
    failed = {r["name"]: r for r in data["results"] if r["status"] == "fails"}
    assert "grasp_only_at_the_ring" in failed
    cex = failed["grasp_only_at_the_ring"]["counterexample"]
    assert cex["loop_start"] is None
    assert {"tick", "inputs", "state", "outputs", "timers"} <= set(cex["steps"][0])
    trace = cex_dir / "grasp_only_at_the_ring.jsonl"
    replay = taskvet("run", str(broken), str(trace), "--json")
    states = [json.loads(line)["state"] for line in replay.stdout.splitlines()]
    assert states == [s["state"] for s in cex["steps"]]
    # The human output shows the counterexample as a table.
    human = taskvet("check", str(broken))
    assert human.returncode == 1 and "grasp_only_at_the_ring (fails)" in human.stdout
    assert "tick  inputs" in human.stdout

    res = taskvet("check", "nope.yaml")
    assert res.returncode == 2 and "Traceback" not in res.stderr


MUTANTS_MORE = [
    (
        "  - {name: go_to_ring, from: I, to: GTR, when: held >= T_conf, reset: [held]}\n",
        "",
        {"held_actions_advance"},
    ),
    (
        "  - {name: ui_grasp, from: UI, to: G, when: user == A05, reset: [band, held]}\n",
        "",
        {"ui_follows_the_surgeon"},
    ),
    (
        "    when: user == ack\n    reset: [band]\n",
        "    when: user == ack\n",
        {"ack_restarts_band"},
    ),
]


@pytest.mark.parametrize(("old", "new", "failing"), MUTANTS_MORE)
def test_more_rules_are_pinned(old: str, new: str, failing: set[str]) -> None:
    test_each_property_fails_where_its_rule_is_broken(old, new, failing)


def test_parameter_constraints() -> None:
    ok = check(load(SPEC))
    assert next(r for r in ok.results if r.name == "parameter_constraints").status == "holds"
    bad = check(load(SPEC, overrides={"T_h": "0.1"}))
    r = next(r for r in bad.results if r.name == "parameter_constraints")
    assert r.status == "fails" and "0 < T_l < T_h < 1" in r.message and "T_h = 0.1" in r.message
    with pytest.raises(SpecError) as info:
        loads(TEXT.replace("  - M_tol > 0\n", "  - M_tol > alpha\n"), "c.yaml")
    assert any(
        "unknown name 'alpha'" in str(p) and "$.constraints[2]" in str(p)
        for p in info.value.problems
    )
