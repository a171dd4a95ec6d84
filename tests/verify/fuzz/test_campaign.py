"""Fuzz campaigns: three ways in agreement, shrunk and saved violations, determinism, the CLI."""

from __future__ import annotations

import json
import math
import os
import pty
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from automaton import compile, load, loads, read_trace
from tests.paths import ROOT, SPEC
from verify.fuzz import tracegen as tg
from verify.fuzz.campaign import CHECK_EVERY, CHECKED, _state_ticks, fuzz
from verify.fuzz.monitor import monitor_trace
from verify.fuzz.product import Product

TASKVET = [sys.executable, "-m", "verify"]


def buggy_text() -> str:
    """The bundled spec with a seeded bug: autonomous moves on a confidence 0.1 below T_h."""
    text = (ROOT / SPEC).read_text()
    bug = "alpha >= T_h - 0.1 and (state == I and action == A04"
    return text.replace("alpha >= T_h and (state == I and action == A04", bug)


def summary(data: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in data.items() if k != "seconds"}


def test_bundled_spec_is_clean_and_covered() -> None:
    c = fuzz(load(SPEC), budget=3000, seed=5)
    data = c.to_json()
    assert data["traces"] == 3000 and data["violations"] == [] and data["disagreements"] == []
    cov = data["coverage"]
    assert cov["unvisited_states"] == [] and cov["unexercised_transitions"] == []
    assert cov["regions"]["covered"] == cov["regions"]["total"]
    assert cov["invalid_samples"]
    assert 0 < data["violation_bound"]["probability"] < 1e-3
    # no violating trace: exactly the sampled traces of every CHECK_EVERY-th batch
    assert data["checked_with_step"] == CHECKED * len(range(0, 3, CHECK_EVERY))


def test_tables_run_batch_and_step_agree_on_generated_traces() -> None:
    spec = load(SPEC)
    product = Product(spec)
    plan = tg.plan(spec, product.a)
    batch = tg.generate(spec, plan, 300, 120, [9, 0])
    invalid = batch.invalid != 0
    bad, states, _taken, _fired = product.walk(product.classes(batch.arrays, invalid))
    assert (compile(spec).run_batch(batch.arrays, valid=~invalid) == states).all()
    names = compile(spec).state_names
    for row in range(0, 300, 7):
        samples = tg.samples(spec, plan, batch, row)
        run = monitor_trace(spec, samples)
        assert [names.index(t.state) for t in run.ticks] == states[row].tolist()
        assert [t.invalid is not None for t in run.ticks] == invalid[row].tolist()
        assert not run.violations and not bad[row]


def test_every_invalid_kind_is_invalid() -> None:
    spec = load(SPEC)
    product = Product(spec)
    plan = tg.plan(spec, product.a)
    batch = tg.generate(spec, plan, 50, 40, [1, 1])
    batch.invalid[:, :] = 0
    kinds = len(tg.INVALID_KINDS)
    for k in range(1, kinds):
        batch.invalid[k, 3 + k] = k
    sup = compile(spec)
    for k in range(1, kinds):
        ticks = sup.run(tg.samples(spec, plan, batch, k))
        assert ticks[3 + k].invalid is not None, tg.INVALID_KINDS[k]
        assert sum(t.invalid is not None for t in ticks) == 1, tg.INVALID_KINDS[k]


def test_seeded_bug_is_found_shrunk_saved_and_replays(tmp_path: Path) -> None:
    spec = loads(buggy_text(), "buggy.yaml")
    c = fuzz(spec, budget=2000, seed=2, out_dir=tmp_path)
    found = {v.property: v for v in c.violations}
    assert "autonomous_moves_need_confidence" in found
    v = found["autonomous_moves_need_confidence"]
    t_h = float(spec.parameters["T_h"].value)
    hold = math.ceil(spec.parameters["T_conf"].value / spec.period)
    # shrunk to the hold: A04 read below T_h (within the bug's 0.1) for T_conf, then the step
    assert v.ticks == hold and v.transition == "go_to_ring"
    assert v.trace is not None and Path(v.trace).exists()
    samples = list(read_trace(v.trace))
    # the shrinker may stop on the bug's threshold itself, which the spec folds to 0.83
    # (0.93 - 0.1 in floats is one double above it)
    low = round(t_h - 0.1, 9)
    assert low <= samples[-1]["alpha"] < t_h and samples[-1]["action"] == "A04"
    run = monitor_trace(spec, samples)
    assert any(x.property == v.property and x.tick == len(samples) - 1 for x in run.violations)
    assert c.disagreements == ()
    # de-duplicated by (property, final transition): no two kept with the same key
    keys = [(x.property, x.transition) for x in c.violations]
    assert len(keys) == len(set(keys))


def test_same_seed_same_result_whatever_the_workers() -> None:
    spec = load(SPEC)
    one = fuzz(spec, budget=2500, seed=11).to_json()
    two = fuzz(spec, budget=2500, seed=11, workers=2).to_json()
    assert summary(one) == summary(two)
    other = fuzz(spec, budget=2500, seed=12).to_json()
    assert summary(other)["coverage"] != summary(one)["coverage"]


def test_dask_local_cluster_gives_the_same_result() -> None:
    import distributed  # the dask extra, part of taskvet[all]

    spec = loads(buggy_text(), "buggy.yaml")
    local = fuzz(spec, budget=2000, seed=4).to_json()
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = fuzz(spec, budget=2000, seed=4, dask=cluster.scheduler_address).to_json()
    assert summary(local) == summary(remote)
    assert remote["violations"]


def run_cli(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*TASKVET, *args], cwd=cwd, capture_output=True, text=True, timeout=300, check=False
    )


def test_cli_fuzz_exit_codes_and_json(tmp_path: Path) -> None:
    ok = run_cli("fuzz", str(SPEC), "--budget", "1500", "--seed", "3", "--json", "-")
    assert ok.returncode == 0, ok.stderr
    data = json.loads(ok.stdout)
    assert {"traces", "coverage", "violations", "seconds", "command"} <= set(data)
    bug = tmp_path / "buggy.yaml"
    bug.write_text(buggy_text())
    out = tmp_path / "cex"
    bad = run_cli(
        "fuzz",
        str(bug),
        "--budget",
        "1500",
        "--seed",
        "3",
        "--out",
        str(out),
        "--json",
        str(tmp_path / "s.json"),
    )
    assert bad.returncode == 1, bad.stderr
    assert "VIOLATED autonomous_moves_need_confidence" in bad.stdout
    data = json.loads((tmp_path / "s.json").read_text())
    v = next(x for x in data["violations"] if x["property"] == "autonomous_moves_need_confidence")
    assert set(v) >= {"property", "trace", "seed", "command"}
    replay = subprocess.run(
        v["command"].replace("taskvet", f"{sys.executable} -m verify", 1).split(),
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    assert replay.returncode == 1 and "autonomous_moves_need_confidence violated" in replay.stdout
    # With --set, the command that replays a saved trace carries the same overrides.
    over = run_cli(
        "fuzz",
        str(bug),
        "--budget",
        "1000",
        "--seed",
        "3",
        "--set",
        "M_tol=1.5",
        "--out",
        str(tmp_path / "cex2"),
        "--json",
        "-",
    )
    assert over.returncode == 1, over.stderr
    command = json.loads(over.stdout)["violations"][0]["command"]
    assert "--set M_tol=1.5" in command
    again = subprocess.run(
        command.replace("taskvet", f"{sys.executable} -m verify", 1).split(),
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    assert again.returncode == 1, again.stdout + again.stderr
    assert run_cli("fuzz", str(SPEC), "--budget", "0").returncode == 2
    broken = tmp_path / "broken.yaml"
    broken.write_text("taskvet: 1\nname: x\n")
    res = run_cli("fuzz", str(broken))
    assert res.returncode == 2 and "Traceback" not in res.stderr and "broken.yaml" in res.stderr


def test_cli_monitor(tmp_path: Path) -> None:
    ok = run_cli("monitor", str(SPEC), "specs/traces/nominal.jsonl")
    assert ok.returncode == 0 and "22 of 22 properties hold" in ok.stdout
    trace = tmp_path / "t.jsonl"
    trace.write_text(
        '{"t": 0.1, "action": "A04", "alpha": 0.9}\n{"t": 0.2, "action": "A04", "alpha": 0.1}\n'
    )
    bug = tmp_path / "nostop.yaml"
    bug.write_text(
        (ROOT / SPEC).read_text().replace("when: alpha <= T_l\n", "when: alpha < 0\n", 1)
    )
    res = run_cli("monitor", str(bug), str(trace), "--json", "-")
    assert res.returncode == 1, res.stderr
    data = json.loads(res.stdout)
    assert {"property": "low_confidence_stops", "tick": 1, "line": 2}.items() <= next(
        v for v in data["violations"] if v["property"] == "low_confidence_stops"
    ).items()
    missing = run_cli("monitor", str(SPEC), str(tmp_path / "none.jsonl"))
    assert missing.returncode == 2 and "Traceback" not in missing.stderr


def _wait_for_traces(fd: int, deadline: float) -> str:
    """What the progress bar wrote to the terminal ``fd`` until it counted a finished trace
    (the campaign is under way), or until ``deadline`` (then the test fails on it)."""
    seen = ""
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 1.0)
        if not ready:
            continue
        try:
            seen += os.read(fd, 4096).decode(errors="replace")
        except OSError:  # the process closed the terminal
            break
        if any(int(n.replace(",", "")) > 0 for n in re.findall(r"([\d,]+)/[\d,]+ traces", seen)):
            return seen
    raise AssertionError(f"no trace finished before the deadline; the terminal showed {seen!r}")


def test_ctrl_c_stops_with_a_partial_report(tmp_path: Path) -> None:
    out = tmp_path / "partial.json"
    # stderr on a terminal, so the progress bar shows how many traces are done: Ctrl-C goes
    # in once some are, however loaded the machine.
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [*TASKVET, "fuzz", str(SPEC), "--budget", "100000000", "--json", str(out)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=slave,
        text=True,
        env={**os.environ, "COLUMNS": "200", "TERM": "xterm"},
        # Ctrl-C as a terminal delivers it, whatever this run inherited (a job started in
        # the background of a shell without job control ignores SIGINT, and so would the
        # campaign, which would then never stop)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    os.close(slave)
    try:
        _wait_for_traces(master, time.monotonic() + 600)
        proc.send_signal(signal.SIGINT)
        stdout, _ = proc.communicate(timeout=600)
        stderr = _drain(master)
    finally:
        proc.kill()
        os.close(master)
    assert proc.returncode == 130, stderr
    data = json.loads(out.read_text())
    assert data["interrupted"] is True and 0 < data["traces"] < 100000000
    assert "interrupted" in stdout and "Traceback" not in stderr


def _drain(fd: int) -> str:
    """Whatever is left to read on the terminal ``fd``."""
    text = ""
    while select.select([fd], [], [], 0.1)[0]:
        try:
            chunk = os.read(fd, 4096)
        except OSError:
            break
        if not chunk:
            break
        text += chunk.decode(errors="replace")
    return text


def test_a_walk_that_disagrees_is_reported(monkeypatch: Any) -> None:
    """The cross-checks are live: a run_batch that enters another state on one tick of the
    checked traces, or a step that does, is reported as a disagreement."""
    from automaton import Supervisor

    real = Supervisor.run_batch

    def off_by_one(self: Supervisor, arrays: Any, valid: Any = None) -> Any:
        states = real(self, arrays, valid).copy()
        states[0, 5] = (states[0, 5] + 1) % len(self.state_names)
        return states

    monkeypatch.setattr(Supervisor, "run_batch", off_by_one)
    c = fuzz(load(SPEC), budget=1000, seed=2, falsify_budget=0)
    (d,) = c.disagreements
    assert d["kind"] == "run_batch" and (d["row"], d["tick"], d["rows"]) == (0, 5, 1)


def test_bad_budgets_are_fuzz_errors() -> None:
    from verify.fuzz.strategies import FuzzError

    for kwargs in ({"budget": 0}, {"budget": 10, "length": 0}):
        try:
            fuzz(load(SPEC), falsify_budget=0, **kwargs)  # type: ignore[arg-type]
        except FuzzError as e:
            assert isinstance(e, ValueError) and "at least 1" in str(e)
        else:
            raise AssertionError(f"no error for {kwargs}")


def test_state_ticks_count_every_tick_by_state_for_few_and_many_states() -> None:
    rng = np.random.default_rng(5)
    for n_states in (3, 16, 17, 40):
        states = rng.integers(0, n_states, (50, 30)).astype(np.int16)
        states[0, 0] = n_states - 1  # the last state visited at least once
        want = np.bincount(states.reshape(-1), minlength=n_states).tolist()
        got = _state_ticks(states, n_states)
        assert got == want and sum(got) == states.size
        assert all(type(x) is int for x in got)
    assert _state_ticks(np.zeros((2, 4), dtype=np.int16), 5) == [8, 0, 0, 0, 0]
