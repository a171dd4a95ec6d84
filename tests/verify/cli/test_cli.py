"""The taskvet command: validate, run, graph; exit codes and one-line errors."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tests.paths import ROOT, SPEC

NOMINAL = ROOT / "specs" / "traces" / "nominal.jsonl"


def taskvet(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("taskvet")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "verify"]
    return subprocess.run(
        [*cmd, *args], input=stdin, capture_output=True, text=True, cwd=ROOT, timeout=60
    )


def test_validate_ok() -> None:
    res = taskvet("validate", str(SPEC))
    assert res.returncode == 0, res.stderr
    assert "ok (8 states, 14 transitions, 4 inputs, 2 timers)" in res.stdout


def test_validate_reports_all_problems_without_traceback(tmp_path: Path) -> None:
    bad = SPEC.read_text().replace("to: GTR, when: user == A04", "to: GRT, when: user == A4")
    bad = bad.replace("when: band > M_tol", "when: band > M_toll")
    path = tmp_path / "bad.yaml"
    path.write_text(bad)
    res = taskvet("validate", str(path))
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    lines = [line for line in res.stderr.splitlines() if line.startswith(str(path))]
    assert len(lines) == 3, res.stderr
    assert any("unknown target state 'GRT'; did you mean" in line for line in lines)
    assert any("'A4' is not a value of user" in line for line in lines)
    assert any("unknown name 'M_toll'; did you mean 'M_tol'?" in line for line in lines)
    for line in lines:
        _file, row, col, _ = line.split(":", 3)
        assert int(row) > 0 and int(col) > 0 and " @ $.transitions[" in line


def test_missing_spec_file() -> None:
    res = taskvet("validate", "no/such.yaml")
    assert res.returncode == 2 and "cannot read the spec" in res.stderr
    assert "Traceback" not in res.stderr


def test_run_human_and_json() -> None:
    res = taskvet("run", str(SPEC), str(NOMINAL))
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert len(lines) == len(NOMINAL.read_text().splitlines())
    assert "GTR" in lines[4] and "[go_to_ring]" in lines[4] and "speed=0.97" in lines[4]
    res = taskvet("run", str(SPEC), str(NOMINAL), "--json")
    records = [json.loads(line) for line in res.stdout.splitlines()]
    assert [r["state"] for r in records][-1] == "End"
    for r in records:
        assert {"tick", "state", "outputs", "timers", "invalid"} <= set(r)
        assert r["invalid"] is None


def test_run_invalid_lines_from_stdin() -> None:
    trace = (
        "\n".join(
            [
                '{"t": 0.05, "action": "A04", "alpha": 0.99}',
                '{"t": 0.1, "action": "A04", "alpha": 0.99}',
                "not json",
                '{"t": 0.3, "action": "A04", "alpha": NaN}',
                "[1, 2]",
                '{"t": 0.2, "action": "A04", "alpha": 0.99}',
                '{"t": 0.5, "action": "A04", "alpha": 0.99, "user": "ack"}',
            ]
        )
        + "\n"
    )
    res = taskvet("run", str(SPEC), "-", "--json", stdin=trace)
    assert res.returncode == 0, res.stderr
    records = [json.loads(line) for line in res.stdout.splitlines()]
    assert len(records) == 7  # no sample dropped
    assert [r["state"] for r in records] == ["I", "GTR", "ERR", "ERR", "ERR", "ERR", "UI"]
    assert "not valid JSON" in records[2]["invalid"]
    assert "alpha: nan is not a finite number" in records[3]["invalid"]
    assert "expected a JSON object, got a list" in records[4]["invalid"]
    assert "t: 0.2 does not increase" in records[5]["invalid"]
    assert [r["line"] for r in records] == [1, 2, 3, 4, 5, 6, 7]
    human = taskvet("run", str(SPEC), "-", stdin=trace)
    assert "invalid: line 3: not valid JSON" in human.stdout


def test_set_overrides() -> None:
    res = taskvet("run", str(SPEC), str(NOMINAL), "--json", "--set", "T_h=0.96")
    states = [json.loads(line)["state"] for line in res.stdout.splitlines()]
    assert "GTR" not in states
    res = taskvet("validate", str(SPEC), "--set", "T_h")
    assert res.returncode == 2 and "expected NAME=VALUE" in res.stderr
    res = taskvet("validate", str(SPEC), "--set", "T_x=1")
    assert res.returncode == 2 and "names no parameter" in res.stderr


@pytest.mark.parametrize(
    "args",
    [("run",), ("run", str(SPEC)), ("bogus",), ("validate", str(SPEC), "--frob"), ("graph",)],
)
def test_usage_errors_are_one_line(args: tuple[str, ...]) -> None:
    res = taskvet(*args)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert res.stderr.startswith("taskvet: error: ")


def test_help_everywhere() -> None:
    for args in [(), ("validate",), ("run",), ("graph",)]:
        res = taskvet(*args, "--help")
        assert res.returncode == 0 and "Usage:" in res.stdout


def test_missing_trace_file() -> None:
    res = taskvet("run", str(SPEC), "nope.jsonl")
    assert res.returncode == 2 and "cannot read the trace" in res.stderr


def test_graph_is_valid_dot(tmp_path: Path) -> None:
    res = taskvet("graph", str(SPEC))
    assert res.returncode == 0
    assert res.stdout.startswith('digraph "pick_and_place" {')
    assert res.stdout.count(" -> ") == 1 + 1 + 8 + 1 + 6 + 6 + 5  # start, invalid, edges
    dot = shutil.which("dot")
    if dot is None:
        pytest.fail("graphviz 'dot' is not installed (.ci/run installs it)")
    svg = subprocess.run([dot, "-Tsvg"], input=res.stdout, capture_output=True, text=True)
    assert svg.returncode == 0, svg.stderr
    assert "<svg" in svg.stdout and "uncertain_too_long" in svg.stdout


def test_check_writes_json_into_a_new_folder_and_reports_unwritable_paths(tmp_path: Path) -> None:
    target = tmp_path / "new" / "folder" / "check.json"
    res = taskvet("check", str(SPEC), "--json", str(target))
    assert res.returncode == 0 and target.exists()
    blocker = tmp_path / "file"
    blocker.write_text("")
    res = taskvet("check", str(SPEC), "--json", str(blocker / "x.json"))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.startswith("taskvet: error: cannot write")


# ------------------------------------------------------------- what a new user runs into

RESERVED_SPEC = """taskvet: 1
name: r
period: 0.1
parameters: {hold: 0.5, in: 0.2}
inputs:
  alpha: {type: real, min: 0, max: 1}
outputs:
  speed: {type: real, min: 0, max: 1}
states:
  Idle: {initial: true, outputs: {speed: 0}}
  Move: {outputs: {speed: alpha}}
on_invalid: Idle
transitions:
  - {name: go, from: Idle, to: Move, when: alpha >= hold}
  - {name: back, from: Move, to: Idle, when: alpha < in}
"""


def test_a_reserved_name_is_one_problem_that_says_what_the_name_means(tmp_path: Path) -> None:
    path = tmp_path / "r.yaml"
    path.write_text(RESERVED_SPEC)
    res = taskvet("validate", str(path))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    problems = [line for line in res.stderr.splitlines() if line.startswith(str(path))]
    assert len(problems) == 2, res.stderr  # no knock-on 'unknown name' in the guards
    assert problems[0].startswith(f"{path}:4:14: parameter name 'hold' is reserved")
    assert "the output value that keeps the last one" in problems[0]
    assert "'in' is reserved" in problems[1] and "membership keyword (x in [A, B])" in problems[1]


def test_monitor_names_every_invalid_sample_and_an_all_invalid_trace_is_no_evidence(
    tmp_path: Path,
) -> None:
    array = tmp_path / "trace.json"
    array.write_text(json.dumps([json.loads(x) for x in NOMINAL.read_text().splitlines()],
                                indent=1))
    res = taskvet("monitor", str(SPEC), str(array))
    assert res.returncode == 1, res.stdout + res.stderr
    invalid = [x for x in res.stdout.splitlines() if ": invalid sample at tick " in x]
    assert len(invalid) == len(array.read_text().splitlines())
    assert "all invalid: no property was judged; the trace is no evidence" in res.stdout
    assert "looks like a JSON array" in res.stderr and "jq -c" in res.stderr
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    res = taskvet("monitor", str(SPEC), str(empty))
    assert res.returncode == 1  # not "0 ticks, all invalid"
    assert res.stdout == f"{empty}: no samples: no property was judged; the trace is no evidence\n"
    typo = tmp_path / "typo.jsonl"
    lines = NOMINAL.read_text().splitlines()
    typo.write_text("\n".join([lines[0].replace('"alpha"', '"alhpa"'), *lines[1:]]) + "\n")
    res = taskvet("monitor", str(SPEC), str(typo), "--json", "-")
    data = json.loads(res.stdout)
    assert data["invalid"][0]["line"] == 1 and "alpha" in data["invalid"][0]["reason"]
    assert data["judged"] == len(lines) - 1 and data["evidence"] is True
    human = taskvet("monitor", str(SPEC), str(typo))
    assert "(1 invalid, not judged)" in human.stdout and human.returncode == 0


def test_run_ends_with_a_count_and_says_what_the_file_looks_like(tmp_path: Path) -> None:
    array = tmp_path / "trace.json"
    array.write_text("[" + ",".join(NOMINAL.read_text().splitlines()) + "]\n")
    res = taskvet("run", str(SPEC), str(array))
    assert res.returncode == 0
    assert res.stderr.splitlines()[0] == f"{array}: 1 samples, 1 invalid"
    assert "looks like a JSON array" in res.stderr
    # an array written one element a line: its lines but the first and last are samples
    rows = NOMINAL.read_text().splitlines()
    lined = tmp_path / "lined.json"
    lined.write_text("[\n" + ",\n".join(rows) + "\n]\n")
    res = taskvet("run", str(SPEC), str(lined))
    count = f"{lined}: {len(rows) + 2} samples, {len(rows) + 1} invalid"
    assert res.stderr.splitlines()[0] == count
    assert "looks like a JSON array" in res.stderr
    res = taskvet("monitor", str(SPEC), str(lined))
    assert "looks like a JSON array" in res.stderr
    ok = taskvet("run", str(SPEC), str(NOMINAL))
    n = len(NOMINAL.read_text().splitlines())
    assert ok.stderr.strip() == f"{NOMINAL}: {n} samples, 0 invalid"
    assert len(ok.stdout.splitlines()) == n  # stdout keeps one line per sample


def test_a_spec_given_as_the_trace_is_named_yaml_past_its_opening_comment(tmp_path: Path) -> None:
    # the bundled spec opens with a comment longer than the lines the guess reads
    assert SPEC.read_text().splitlines()[0].startswith("#")
    for command in ("run", "monitor"):
        res = taskvet(command, str(SPEC), str(SPEC))
        assert "Traceback" not in res.stderr
        assert f"hint: {SPEC} looks like YAML (a spec?)" in res.stderr, command
    commented = tmp_path / "commented.jsonl"
    commented.write_text("# not JSON\n" * 30)
    res = taskvet("run", str(SPEC), str(commented))
    assert res.stderr.splitlines()[0] == f"{commented}: 30 samples, 30 invalid"
    assert "hint:" not in res.stderr  # nothing but comments: no guess


def test_a_trace_given_as_the_spec_gets_a_hint() -> None:
    res = taskvet("run", str(NOMINAL), str(SPEC))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "hint: " in res.stderr and "looks like JSON Lines, a trace, not a spec" in res.stderr


def _commands() -> dict[str, Any]:
    """Every taskvet command by what is typed after ``taskvet`` ("risk fit", "perception eval";
    ``risk check`` is ``taskvet risk SPEC``)."""
    import click

    from verify.cli import main

    out: dict[str, Any] = {}

    def walk(cmd: click.Command, name: str) -> None:
        if isinstance(cmd, click.Group):
            ctx = click.Context(cmd)
            for sub in cmd.list_commands(ctx):
                found = cmd.get_command(ctx, sub)
                assert found is not None, sub
                walk(found, "risk" if f"{name} {sub}" == "risk check" else f"{name} {sub}")
        else:
            out[name] = cmd

    ctx = click.Context(main)
    for sub in main.list_commands(ctx):
        found = main.get_command(ctx, sub)
        assert found is not None, sub
        walk(found, sub)
    if "perception" not in main.list_commands(ctx):  # mounted when the command line runs
        from perception.commands import group

        walk(group, "perception")
    assert "perception eval" in out and "risk fit" in out and "risk" in out
    return out


def test_every_option_of_every_command_has_a_help_text() -> None:
    import click

    bare = [f"{name} {p.opts[0]}" for name, cmd in _commands().items() for p in cmd.params
            if isinstance(p, click.Option) and not p.help]
    assert bare == []


def test_the_readme_command_list_names_every_option() -> None:
    import click

    text = (ROOT / "README.md").read_text()
    start = text.index("## Command line")
    listing = text[start:text.index("```\n", text.index("```", start) + 3)]
    missing = []
    for name, cmd in _commands().items():
        if name.startswith("perception "):
            # one line names the group's commands and points to the perception section
            group = re.search(r"^taskvet perception (\S+)", listing, re.M)
            assert group is not None and name.split()[1] in group.group(1).split("|"), name
            continue
        entry = re.search(rf"^taskvet {name}\b.*?(?=^taskvet |\Z)", listing, re.M | re.S)
        assert entry is not None, f"taskvet {name} is not in the README's command list"
        options = [p for p in cmd.params if isinstance(p, click.Option) and p.opts[0] != "--help"]
        missing += [f"{name} {p.opts[0]}" for p in options
                    if not any(o in entry.group(0) for o in [*p.opts, *p.secondary_opts])]
    assert missing == []


def test_a_usage_error_names_the_command_also_under_python_m_verify(tmp_path: Path) -> None:
    # started as 'python -m verify', the command path has more words than 'taskvet'
    for args, command in ((["run", str(SPEC), str(tmp_path)], "run"),
                          (["risk", "fit"], "risk fit"), (["nosuch"], "")):
        res = subprocess.run([sys.executable, "-m", "verify", *args], capture_output=True,
                             text=True, timeout=120, check=False)
        assert res.returncode == 2
        see = f"taskvet {command} --help" if command else "taskvet --help"
        assert res.stderr.strip().endswith(f"(see '{see}')"), res.stderr
