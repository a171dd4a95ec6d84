"""``taskvet check SPEC``: prove the properties and built-in checks over all input sequences."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import click

from verify.cli.options import format_value, load_spec, set_option, workers_option, write_json


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[k])) for r in [header, *rows]) for k in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(header, widths, strict=True)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    for r in rows:
        lines.append("  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
    return "\n".join(lines)


def _steps_table(steps: Sequence[dict[str, Any]], loop_start: int | None = None) -> str:
    """A counterexample as a table; a lasso's loop is marked where it starts."""
    if not steps:
        return "(no sample: the initial configuration, before the first one)"
    rows = []
    for s in steps:
        inputs = " ".join(f"{k}={format_value(v)}" for k, v in s["inputs"].items())
        outputs = " ".join(f"{k}={format_value(v)}" for k, v in s["outputs"].items())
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


@click.command()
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
@workers_option("Processes that check mutants (the same result for any number).")
@set_option
def check(
    spec: str,
    json_out: str | None,
    cex_dir: str | None,
    with_mutants: bool,
    workers: int,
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

        mutation = mutation_run(model, report, workers=workers)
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
