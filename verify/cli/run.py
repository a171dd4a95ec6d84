"""``taskvet run SPEC TRACE``: the supervisor over a JSON Lines trace, one line per sample."""

from __future__ import annotations

import json
import sys

import click

from automaton import compile, read_trace, shipped
from automaton.supervisor import Tick
from verify.cli.options import format_value, load_spec, set_option, trace_hint


def _human(tick: Tick, line: int) -> str:
    t = "-" if tick.t is None else repr(tick.t)
    outs = " ".join(f"{k}={format_value(v)}" for k, v in tick.outputs.items())
    timers = " ".join(f"{k}={v!r}" for k, v in tick.timers.items())
    text = f"{tick.tick:>5}  t={t:<8} {tick.state:<6} {outs}"
    if timers:
        text += f"  {timers}"
    if tick.transition:
        text += f"  [{tick.transition}]"
    if tick.invalid is not None:
        text += f"  invalid: line {line}: {tick.invalid}"
    return text


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.argument("trace", type=click.Path(dir_okay=False, allow_dash=True))
@click.option("--json", "as_json", is_flag=True, help="One JSON object per sample.")
@click.option(
    "--shipped",
    "shipped_only",
    is_flag=True,
    help="Run what ships: the spec without its environment models; the inputs they drive "
    "are read from TRACE.",
)
@set_option
def run(spec: str, trace: str, as_json: bool, shipped_only: bool, sets: tuple[str, ...]) -> None:
    """Run SPEC's supervisor over TRACE (JSON Lines; '-' reads stdin), one line per sample.

    Invalid samples are not errors: the supervisor enters its on_invalid state and the line
    says why; a last line on stderr counts the samples and the invalid ones. With --json each
    line has the keys tick, t, line, state, outputs, timers, transition and invalid (null
    when the sample was valid). A spec with environment models runs them too (a
    counterexample replays as checked), unless --shipped.
    """
    loaded = load_spec(spec, sets)
    sup = compile(shipped(loaded) if shipped_only else loaded)
    state = sup.initial()
    out = sys.stdout
    samples = invalid = 0
    first_invalid = False
    for line, sample in enumerate(read_trace(trace), start=1):
        state, tick = sup.step(state, sample)
        samples += 1
        invalid += tick.invalid is not None
        first_invalid |= line == 1 and tick.invalid is not None
        if as_json:
            record = tick.to_json()
            record["line"] = line
            out.write(json.dumps(record) + "\n")
        else:
            out.write(_human(tick, line) + "\n")
    if not as_json:  # the count goes to stderr: stdout keeps one line per sample
        click.echo(f"{trace}: {samples} samples, {invalid} invalid", err=True)
        if first_invalid and trace_hint(trace):  # e.g. a JSON array, one element a line
            click.echo(f"hint: {trace_hint(trace)}", err=True)
