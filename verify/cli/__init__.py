"""The ``taskvet`` command.

    taskvet validate SPEC            check a spec; exit 0, or its problems and exit 2
    taskvet run SPEC TRACE [--json]  run the supervisor over a JSON Lines trace ('-' is stdin)
    taskvet graph SPEC               the automaton as Graphviz DOT

Every command takes ``--set NAME=VALUE`` (repeatable) to override a parameter. Exit codes:
0 success, 2 spec, trace or usage errors (a one-line message, never a traceback).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from typing import Any

import click

from automaton import TaskvetError, compile, read_trace
from automaton.graph import to_dot
from automaton.supervisor import Tick
from verify.cli.options import load_spec, set_option, write_json


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="taskvet")
def main() -> None:
    """taskvet: specify, verify, fuzz and review task automata such as a surgical robot's
    supervisor."""


@main.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@set_option
def validate(spec: str, sets: tuple[str, ...]) -> None:
    """Check SPEC; print its problems (FILE:LINE:COL: message @ path) and exit 2 if any."""
    model = load_spec(spec, sets)
    click.echo(
        f"{spec}: ok ({len(model.states)} states, {len(model.transitions)} transitions, "
        f"{len(model.inputs)} inputs, {len(model.timers)} timers)"
    )


def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def _human(tick: Tick, line: int) -> str:
    t = "-" if tick.t is None else repr(tick.t)
    outs = " ".join(f"{k}={_format_value(v)}" for k, v in tick.outputs.items())
    timers = " ".join(f"{k}={v!r}" for k, v in tick.timers.items())
    text = f"{tick.tick:>5}  t={t:<8} {tick.state:<6} {outs}"
    if timers:
        text += f"  {timers}"
    if tick.transition:
        text += f"  [{tick.transition}]"
    if tick.invalid is not None:
        text += f"  invalid: line {line}: {tick.invalid}"
    return text


@main.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.argument("trace", type=click.Path(dir_okay=False, allow_dash=True))
@click.option("--json", "as_json", is_flag=True, help="One JSON object per sample.")
@set_option
def run(spec: str, trace: str, as_json: bool, sets: tuple[str, ...]) -> None:
    """Run SPEC's supervisor over TRACE (JSON Lines; '-' reads stdin), one line per sample.

    Invalid samples are not errors: the supervisor enters its on_invalid state and the line
    says why. With --json each line has the keys tick, t, line, state, outputs, timers,
    transition and invalid (null when the sample was valid).
    """
    sup = compile(load_spec(spec, sets))
    state = sup.initial()
    out = sys.stdout
    for line, sample in enumerate(read_trace(trace), start=1):
        state, tick = sup.step(state, sample)
        if as_json:
            record = tick.to_json()
            record["line"] = line
            out.write(json.dumps(record) + "\n")
        else:
            out.write(_human(tick, line) + "\n")


@main.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@set_option
def graph(spec: str, sets: tuple[str, ...]) -> None:
    """Print SPEC's automaton as Graphviz DOT (pipe it to `dot -Tsvg`)."""
    click.echo(to_dot(load_spec(spec, sets)), nl=False)


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[k])) for r in [header, *rows]) for k in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(header, widths, strict=True)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    for r in rows:
        lines.append("  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
    return "\n".join(lines)


def _steps_table(steps: Sequence[dict[str, Any]], loop_start: int | None = None) -> str:
    """A counterexample as a table; a lasso's loop is marked where it starts."""
    rows = []
    for s in steps:
        inputs = " ".join(f"{k}={_format_value(v)}" for k, v in s["inputs"].items())
        outputs = " ".join(f"{k}={_format_value(v)}" for k, v in s["outputs"].items())
        timers = " ".join(f"{k}={v!r}" for k, v in s["timers"].items())
        tick = str(s["tick"])
        if loop_start is not None and s["tick"] == loop_start:
            tick += " (loop)"
        rows.append([tick, inputs, s["state"], outputs, timers])
    table = _table(rows, ["tick", "inputs", "state", "outputs", "timers"])
    if loop_start is not None and steps:
        last = steps[-1]["tick"]
        table += f"\n(ticks {loop_start} to {last} then repeat forever)"
    return table


@main.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("--json", "json_out", metavar="FILE|-", help="Write the results as JSON.")
@click.option(
    "--cex-dir",
    type=click.Path(file_okay=False),
    help="Write each counterexample and witness as DIR/<result name>.jsonl.",
)
@click.option(
    "--mutants",
    "with_mutants",
    is_flag=True,
    help="Also check mutants of the spec's logic and report which the properties kill.",
)
@set_option
def check(
    spec: str,
    json_out: str | None,
    cex_dir: str | None,
    with_mutants: bool,
    sets: tuple[str, ...],
) -> None:
    """Prove SPEC's properties and built-in checks over all input sequences.

    Exit 0 when everything holds, 1 when a check fails or a property is vacuous. Surviving
    mutants are reported (a hole in the property suite) but do not change the exit code.
    """
    from pathlib import Path

    from automaton.trace import dump_samples
    from verify.check.checker import check as run_check

    model = load_spec(spec, sets)
    report = run_check(model)
    mutation = None
    if with_mutants:
        from verify.check.mutation import mutation_run

        mutation = mutation_run(model, report)
    rows = [[r.name, r.kind, r.status, r.message] for r in report.results]
    if json_out != "-":
        click.echo(_table(rows, ["result", "kind", "status", "detail"]))
        click.echo(
            f"\n{report.configurations} configurations, {report.edges} edges, "
            f"{report.seconds:.2f} s"
        )
        for r in report.results:
            if r.counterexample is not None and r.status != "holds":
                click.echo(f"\n{r.name} ({r.status}): {r.message}")
                click.echo(_steps_table(r.counterexample.steps, r.counterexample.loop_start))
        if mutation is not None:
            click.echo(
                f"\nmutants: {len(mutation.killed)} of {mutation.total} killed, "
                f"{len(mutation.equivalent)} equivalent (score {mutation.score:.3f}); surviving:"
            )
            click.echo(
                _table([[m.name, m.description] for m in mutation.survivors], ["mutant", "change"])
            )
    if json_out is not None:
        data = report.to_json()
        if mutation is not None:
            data["mutants"] = mutation.to_json()
        write_json(data, json_out)
    if cex_dir is not None:
        out = Path(cex_dir)
        out.mkdir(parents=True, exist_ok=True)
        for r in report.results:
            if r.counterexample is not None:
                (out / f"{r.name}.jsonl").write_text(dump_samples(r.counterexample.samples))
    if not report.ok:
        raise click.exceptions.Exit(1)


def _mount_optional() -> None:
    """Commands of packages whose extras may be absent mount themselves when importable."""
    import importlib

    try:
        module = importlib.import_module("perception.commands")
    except ImportError:
        return
    group = getattr(module, "group", None)
    if isinstance(group, click.Command):
        main.add_command(group)


def entry(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code instead of raising SystemExit."""
    _mount_optional()
    try:
        code = main.main(args=list(argv) if argv is not None else None, standalone_mode=False)
        if isinstance(code, int):  # click returns an Exit's code when not standalone
            return code
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except click.UsageError as exc:
        hint = (
            f" (see 'taskvet {exc.ctx.command_path.split(' ', 1)[1]} --help')"
            if (exc.ctx is not None and " " in exc.ctx.command_path)
            else " (see 'taskvet --help')"
        )
        click.echo(f"taskvet: error: {exc.format_message()}{hint}", err=True)
        return 2
    except click.Abort:
        click.echo("taskvet: interrupted", err=True)
        return 130
    except TaskvetError as exc:
        click.echo(str(exc), err=True)
        return 2
    except BrokenPipeError:
        return 0
    except OSError as exc:  # an output file or folder that cannot be written
        where = f" {exc.filename}" if exc.filename else ""
        click.echo(f"taskvet: error: cannot write{where}: {exc.strerror or exc}", err=True)
        return 2
    except KeyboardInterrupt:
        click.echo("taskvet: interrupted", err=True)
        return 130
    return 0


def main_entry() -> None:
    sys.exit(entry())


from verify.cli.export import export  # noqa: E402

main.add_command(export)

from verify.cli.replay import replay  # noqa: E402

main.add_command(replay)

from verify.cli.experiment import episodes, experiment  # noqa: E402

main.add_command(experiment)
main.add_command(episodes)

from verify.cli.fuzz import fuzz, monitor  # noqa: E402

main.add_command(fuzz)
main.add_command(monitor)

from verify.cli.report import report  # noqa: E402

main.add_command(report)
