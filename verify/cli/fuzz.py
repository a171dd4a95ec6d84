"""``taskvet fuzz`` and ``taskvet monitor``.

    taskvet fuzz SPEC --budget N --seed S [--workers K] [--dask ADDRESS] [--json FILE|-]
                      [--out DIR] [--ticks T]
    taskvet monitor SPEC TRACE [--json FILE|-]

Both exit 0 when no property was violated, 1 when one was, 2 on spec, trace or usage errors.
"""

from __future__ import annotations

import json
import shlex
from typing import Any

import click

from automaton import read_trace
from verify.cli.options import (
    load_spec,
    set_option,
    trace_hint,
    workers_option,
    write_json,
)


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option(
    "--budget",
    type=click.IntRange(min=1),
    default=100_000,
    show_default=True,
    help="Number of traces to run.",
)
@click.option(
    "--seed", type=click.IntRange(min=0), default=0, show_default=True,
    help="Seed of the trace generator: the same seed gives the same traces.",
)
@click.option(
    "--ticks", type=click.IntRange(min=1), default=200, show_default=True, help="Ticks per trace."
)
@workers_option("Local worker processes.")
@click.option(
    "--dask",
    "dask_address",
    metavar="ADDRESS",
    help="Run the batches on this Dask scheduler (taskvet[dask]).",
)
@click.option(
    "--falsify",
    "falsify_budget",
    type=click.IntRange(min=0),
    default=1000,
    show_default=True,
    help="Traces of robustness-guided falsification after the random ones (0: none).",
)
@click.option("--json", "json_out", metavar="FILE|-", help="Write the summary as JSON.")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default="out/fuzz",
    show_default=True,
    help="Folder for the shrunk violating traces.",
)
@set_option
def fuzz(
    spec: str,
    budget: int,
    seed: int,
    ticks: int,
    workers: int,
    dask_address: str | None,
    falsify_budget: int,
    json_out: str | None,
    out_dir: str,
    sets: tuple[str, ...],
) -> None:
    """Fuzz SPEC's supervisor and monitors with BUDGET synthetic traces.

    Each violation is shrunk to a minimal trace saved in --out with the command that replays
    it; the summary gives coverage of states, transitions and input regions.
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from verify.fuzz.campaign import fuzz as run_fuzz

    model = load_spec(spec, sets)
    if dask_address is not None:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise click.UsageError(
                "--dask needs Dask distributed: pip install 'taskvet[dask]'"
            ) from None
    console = Console(stderr=True)
    columns = (
        TextColumn("fuzz"),
        BarColumn(),
        TextColumn("{task.completed:,.0f}/{task.total:,.0f} traces"),
        TextColumn("{task.fields[rate]:,.0f} traces/s"),
        TextColumn("{task.fields[found]} violated"),
        TimeElapsedColumn(),
    )
    command = (
        f"taskvet fuzz {spec} --budget {budget} --seed {seed} --ticks {ticks}"
        + (f" --falsify {falsify_budget}")
        + "".join(f" --set {s}" for s in sets)
    )
    with Progress(*columns, console=console, disable=not console.is_terminal) as bar:
        task = bar.add_task("fuzz", total=budget, rate=0.0, found=0)
        import time

        t0 = time.perf_counter()

        def progress(done: int, found: int, _nodes: int, _pct: float) -> None:
            rate = done / max(time.perf_counter() - t0, 1e-9)
            bar.update(task, completed=done, rate=rate, found=found)

        campaign = run_fuzz(
            model,
            budget,
            seed,
            workers=workers,
            dask=dask_address,
            length=ticks,
            out_dir=out_dir,
            # how the saved traces' commands name the spec: with the same overrides
            spec_path=" ".join([shlex.quote(spec), *(f"--set {shlex.quote(x)}" for x in sets)]),
            progress=progress,
            falsify_budget=falsify_budget,
        )
    data = campaign.to_json()
    data["command"] = command
    if json_out != "-":
        _summary(campaign, seed)
    if json_out is not None:
        write_json(data, json_out)
    if campaign.interrupted:
        raise click.exceptions.Exit(130)
    if campaign.violations or campaign.disagreements:
        raise click.exceptions.Exit(1)


def _summary(campaign: Any, seed: int) -> None:
    """The human summary: traces, coverage, each violation and its command, the bound."""
    cov = campaign.coverage
    status = " (interrupted: partial report)" if campaign.interrupted else ""
    click.echo(
        f"{campaign.traces:,} traces of {campaign.length} ticks in {campaign.seconds:.1f} s"
        f"{status}; seed {seed}"
    )
    click.echo(
        f"coverage: {len(cov['states']) - len(cov['unvisited_states'])}/{len(cov['states'])}"
        f" states, {len(cov['transitions']) - len(cov['unexercised_transitions'])}/"
        f"{len(cov['transitions'])} transitions, {cov['regions']['covered']}/"
        f"{cov['regions']['total']} input regions, {cov['abstract_edges']['covered']}/"
        f"{cov['abstract_edges']['total']} abstract edges"
    )
    if cov["unexercised_transitions"]:
        click.echo("never exercised: " + ", ".join(cov["unexercised_transitions"]))
    for v in campaign.violations:
        n = campaign.violating_traces[v.property]
        how = f"{n:,} traces" if n else "found by robustness-guided falsification"
        click.echo(
            f"VIOLATED {v.property}: {how}; minimal trace of {v.ticks} ticks "
            f"(last transition {v.transition or 'none'}): {v.command}"
        )
    for d in campaign.disagreements:
        click.echo(f"DISAGREEMENT (a taskvet bug, please report): {json.dumps(d)}")
    if not campaign.violations:
        bound = campaign.violation_bound
        click.echo(
            f"no violation; at {bound['confidence']:.0%} confidence a trace of this "
            f"generator violates a property with probability below "
            f"{bound['probability']:.2g}"
        )


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.argument("trace", type=click.Path(dir_okay=False, allow_dash=True))
@click.option("--json", "json_out", metavar="FILE|-", help="Write the verdicts as JSON.")
@set_option
def monitor(spec: str, trace: str, json_out: str | None, sets: tuple[str, ...]) -> None:
    """Check TRACE against every monitorable property of SPEC (invariants, bounded
    responses, precedences, past-time LTL); exit 1 if one is violated.

    Every invalid sample is listed; invalid ticks are not judged, and a trace without a valid
    sample is no evidence (exit 1)."""
    from verify.fuzz.monitor import monitor_trace

    model = load_spec(spec, sets)
    run = monitor_trace(model, list(read_trace(trace)))
    invalid = [(k, t.invalid) for k, t in enumerate(run.ticks) if t.invalid is not None]
    judged = len(run.ticks) - len(invalid)
    data = {
        "spec": spec,
        "trace": trace,
        "ticks": len(run.ticks),
        "invalid": [{"tick": k, "line": k + 1, "reason": why} for k, why in invalid],
        "judged": judged,
        "evidence": judged > 0,
        "monitored": list(run.monitored),
        "violations": [
            {
                "property": v.property,
                "tick": v.tick,
                "line": v.line,
                "t": v.t,
                "margin": None if v.margin in (float("inf"), float("-inf")) else v.margin,
            }
            for v in run.violations
        ],
    }
    if json_out != "-":
        for k, why in invalid:
            click.echo(f"{trace}:{k + 1}: invalid sample at tick {k}: {why}")
        for v in run.violations:
            click.echo(f"{trace}:{v.line}: {v.property} violated at tick {v.tick} (t={v.t})")
        click.echo(_verdict(trace, run, len(invalid)))
        if (not judged or (invalid and invalid[0][0] == 0)) and trace_hint(trace):
            click.echo(f"hint: {trace_hint(trace)}", err=True)
    if json_out is not None:
        write_json(data, json_out)
    if run.violations or not judged:
        raise click.exceptions.Exit(1)


def _verdict(trace: str, run: Any, invalid: int) -> str:
    """The last line: what was judged, and that invalid ticks were not."""
    ticks = len(run.ticks)
    if ticks == 0:
        return f"{trace}: no samples: no property was judged; the trace is no evidence"
    if ticks == invalid:
        return (f"{trace}: {ticks} ticks, all invalid: no property was judged; "
                "the trace is no evidence")
    held = len(run.monitored) - len({v.property for v in run.violations})
    text = f"{trace}: {ticks} ticks"
    if invalid:
        text += f" ({invalid} invalid, not judged)"
    return f"{text}; {held} of {len(run.monitored)} properties hold on the valid ticks" \
        if invalid else f"{text}, {held} of {len(run.monitored)} properties hold"
