"""taskvet risk on generated task automata with generated error models: the exact solver
against Storm (the PRISM export, relative 1e-9), and against simulation.

Each spec is a random perception-driven task: a chain of steps advanced on confident readings
of the next action (some only once the arm is at its goal), a failure state on low confidence,
an uncertainty timer that hands control to the surgeon, and random extra transitions; the
states that wait for the surgeon are named at random, so nothing depends on the bundled
spec's names. Each error model is a random chain over (read action, alpha class) per true
action, with random dwell times, arrivals and surgeon answers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from automaton import Spec, loads
from verify.risk import ErrorModel, TaskModel, export_prism, risk_analysis
from verify.risk.product import alpha_cuts
from verify.risk.risks import parse_risks
from verify.risk.storm import storm_values

SEEDS = range(20)


def task_spec(seed: int) -> Spec:
    rng = np.random.default_rng([seed, 11])
    k = int(rng.integers(2, 5))  # actions
    actions = [f"B{j}" for j in range(1, k + 1)]
    lo = float(rng.choice([0.1, 0.125, 0.2, 0.3]))
    hi = float(rng.choice([0.5, 0.6, 0.75, 0.9]))
    tol = float(rng.choice([0.2, 0.3, 0.5]))
    halt, ask = rng.choice(["Halt", "Stop", "Fault", "Wait4Ack"]), rng.choice(["Ask", "Query"])
    steps = [f"S{j}" for j in range(k)]
    lines = [
        "taskvet: 1", f"name: task{seed}", "period: 0.1",
        f"parameters: {{lo: {lo}, hi: {hi}, tol: {tol}}}",
        "inputs:",
        f"  action: {{type: enum, values: [{', '.join(actions)}]}}",
        "  alpha: {type: real, min: 0, max: 1}",
        "  at_goal: {type: bool, default: false}",
        f"  user: {{type: enum, values: [idle, ok, {', '.join(actions)}], default: idle}}",
        "timers:", "  band: {while: lo < alpha < hi}",
        "outputs:",
        "  speed: {type: real, min: 0, max: 1}",
        "  goal: {type: enum, values: [none, here, there]}",
        "states:",
    ]
    for j, s in enumerate(steps):
        initial = "initial: true, " if j == 0 else ""
        final = "final: true, " if j == k - 1 else ""
        moving = j > 0 and bool(rng.integers(0, 2))
        goal = ["here", "there"][j % 2] if moving else "none"
        speed = "alpha" if moving else "0"
        lines.append(f"  {s}: {{{initial}{final}outputs: {{speed: {speed}, goal: {goal}}}}}")
    lines += [f"  {halt}: {{outputs: {{speed: 0, goal: none}}}}",
              f"  {ask}: {{outputs: {{speed: 0, goal: none}}}}",
              f"on_invalid: {halt}", "transitions:",
              f"  - {{from: any, to: {halt}, when: alpha <= lo}}",
              f"  - {{from: {halt}, to: {ask}, when: user == ok, reset: [band]}}"]
    for j, s in enumerate(steps):
        lines.append(f"  - {{from: {ask}, to: {s}, when: user == {actions[j]}, reset: [band]}}")
    lines.append(f"  - {{from: any, except: [{halt}, {ask}], to: {ask}, when: band > tol}}")
    for j in range(1, k):
        at_goal = " and at_goal" if rng.integers(0, 3) == 0 and j > 1 else ""
        lines.append(f"  - {{from: {steps[j - 1]}, to: {steps[j]}, "
                     f"when: alpha >= hi and action == {actions[j]}{at_goal}}}")
    for _ in range(int(rng.integers(0, 3))):  # a step back on a confident earlier action
        j = int(rng.integers(1, k))
        back = int(rng.integers(0, j))
        lines.append(f"  - {{from: {steps[j]}, to: {steps[back]}, "
                     f"when: alpha >= hi and action == {actions[back]}}}")
    horizon = int(rng.integers(5, 40))
    lines += [
        "risks:",
        "  - {name: misread, probability: F misread, bound: '<= 1'}",
        f"  - {{name: misread_soon, probability: F misread, within: {horizon} ticks, "
        "bound: '<= 1'}",
        f"  - {{name: done_without_asking, probability: not state == {ask} U state == "
        f"{steps[-1]}, bound: '>= 0'}}",
        f"  - {{name: moves_on_wrong_truth, probability: F (speed > 0 and truth != "
        f"{actions[-1]} and state == {steps[-1]}), bound: '<= 1'}}",
        f"  - {{name: ticks, expected: ticks, until: state == {steps[-1]}, bound: '>= 0'}}",
        f"  - {{name: asks, expected: ui_entries, until: state == {steps[-1]}, bound: '>= 0'}}",
    ]
    return loads("\n".join(lines) + "\n", f"task{seed}.yaml")


def error_model(spec: Spec, seed: int) -> ErrorModel:
    """A random error model that resolves every alpha comparison of ``spec``."""
    rng = np.random.default_rng([seed, 12])
    domain = spec.inputs["action"].domain
    actions = tuple(domain.values)  # type: ignore[attr-defined]
    risks = parse_risks(spec, actions)
    cuts = alpha_cuts(spec, actions, [a for r in risks for a in r.atoms.values()])
    n_a, n_p = len(actions), len(actions) * (len(cuts) + 1)
    correct = [[a * (len(cuts) + 1) + c for c in range(len(cuts) + 1)] for a in range(n_a)]

    def row(a: int) -> np.ndarray:
        w = rng.random(n_p) * (rng.random(n_p) < 0.5)
        w[correct[a]] += 3 * rng.random(len(correct[a]))  # mostly right, in various classes
        return w / w.sum()

    initial = np.stack([row(a) for a in range(n_a)])
    transition = np.stack([np.stack([row(a) for _ in range(n_p)]) for a in range(n_a)])
    nxt = tuple(tuple(float(j == min(a + 1, n_a - 1)) for j in range(n_a)) for a in range(n_a))
    task = TaskModel(
        phases=tuple(int(rng.integers(1, 4)) for _ in actions),
        leave=tuple(float(rng.uniform(0.1, 0.6)) for _ in actions),
        next_action=nxt,
        arrival={"here": float(rng.uniform(0.1, 0.9)), "there": float(rng.uniform(0.1, 0.9))},
        ack=float(rng.uniform(0.1, 1.0)),
        answer=float(rng.uniform(0.1, 1.0)),
        waits=bool(rng.integers(0, 2)),
    )
    return ErrorModel(actions=actions, alpha_cuts=cuts, initial=initial, transition=transition,
                      counts=np.zeros((n_a, n_p, n_p)), prior=1.0, task=task)


@pytest.mark.parametrize("seed", SEEDS)
def test_storm_agrees_on_generated_tasks(seed: int, tmp_path: Path) -> None:
    pytest.importorskip("stormpy", reason="stormpy is a test dependency")
    spec = task_spec(seed)
    result = risk_analysis(spec, error_model(spec, seed))
    assert result.product.n_states > 1
    model_path, props_path = export_prism(result.product, result.risks, tmp_path / "task")
    for storm, r in zip(storm_values(model_path, props_path), result.risks,
                        strict=True):
        assert np.isfinite(r.value)
        assert storm == pytest.approx(r.value, rel=1e-9, abs=1e-12), (seed, r.name)


@pytest.mark.parametrize("seed", [0, 7, 13])
def test_simulation_agrees_on_generated_tasks(seed: int) -> None:
    spec = task_spec(seed)
    result = risk_analysis(spec, error_model(spec, seed), smc_runs=3000, seed=seed)
    for r in result.risks:
        assert r.smc is not None
        lo, hi = r.smc.interval
        if r.kind == "probability":
            assert lo - 1e-12 <= r.value <= hi + 1e-12, (seed, r.name, r.value, r.smc)


def test_the_waiting_states_come_from_the_guards() -> None:
    """Renaming the bundled spec's ERR and UI changes no risk."""
    from automaton import load
    from verify.risk import load_error_model

    text = Path("specs/pick_and_place.yaml").read_text()
    import re

    renamed = re.sub(r"\bUI\b", "AskSurgeon", re.sub(r"\bERR\b", "Halted", text))
    model = load_error_model("models/tifc_error_model.json")
    before = {r.name: r.value for r in risk_analysis(load("specs/pick_and_place.yaml"),
                                                      model).risks}
    after = {r.name: r.value for r in risk_analysis(loads(renamed, "renamed.yaml"),
                                                     model).risks}
    assert after == pytest.approx(before, rel=1e-12)
    assert before["ui_requests_per_task"] > 0
