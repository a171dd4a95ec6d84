"""``taskvet experiment`` and ``taskvet episodes``: the whole loop over many surgeons.

    taskvet experiment SPEC --model MODEL --runs N --seed S [--workers K | --dask ADDR]
                       [--json F|-] [--out DIR] [--no-baseline] [--max-time T] [--set K=V]
                       [--lookahead-model AHEAD]
    taskvet episodes SPEC --users U --trials T [--first-user N] [--first-trial F] [--population P]
                     [--model MODEL] [--max-stall S] --out FILE [--workers K | --dask ADDR]

``experiment`` exits 0 when every run was safe, 1 when one was not, 2 on usage errors.
``episodes`` records perception training data from the closed loop (the format of
:func:`perception.synthetic.read_trials`, for ``taskvet perception train --data FILE``).
"""

from __future__ import annotations

import math
import shlex
from typing import Any

import click

from verify.cli.options import load_spec, set_option, write_json

_POPULATIONS = {"training": 0, "experiment": 1}


def _bar(label: str, total: int) -> Any:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    return Progress(TextColumn(label), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                    TimeElapsedColumn(), console=console, disable=not console.is_terminal)


def _check_dask(address: str | None) -> None:
    if address is not None:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise click.UsageError(
                "--dask needs Dask distributed: pip install 'taskvet[dask]'"
            ) from None


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _fmt(x: float | None, digits: int = 2) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _lines(summary: dict[str, Any], name: str) -> list[str]:
    lo, hi = summary["success_interval"]
    tt, conf = summary["task_time"], summary["confidence"]
    return [
        f"{name}:",
        f"  success        {_pct(summary['success_rate'])} [{_pct(lo)}, {_pct(hi)}] of "
        f"{summary['runs']} runs; {summary['unsafe_runs']} unsafe",
        f"  misread moves  {summary['misread_transitions_per_run']:.3f} per run "
        f"[{summary['misread_interval'][0]:.3f}, {summary['misread_interval'][1]:.3f}]",
        f"  UI requests    {summary['ui_per_run']:.3f} per run; ERR {summary['err_per_run']:.3f}",
        f"  task time      median {_fmt(tt['median'], 1)} s, p90 {_fmt(tt['p90'], 1)} s",
        f"  alpha          true positives {_fmt(conf['true_positive_mean'])}, false positives "
        f"{_fmt(conf['false_positive_mean'])} (thesis {conf['thesis']['true_positive_mean']}"
        f" / {conf['thesis']['false_positive_mean']})",
    ]


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("--model", required=True, type=click.Path(dir_okay=False),
              help="The perception network in the loop (e.g. models/tifc.pt).")
@click.option("--runs", type=click.IntRange(min=1), default=200, show_default=True,
              help="Number of seeded surgeons.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the first run.")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Processes running the runs.")
@click.option("--dask", "dask_address", metavar="ADDRESS", default=None,
              help="Run on a Dask scheduler instead (needs taskvet[dask]).")
@click.option("--json", "json_out", metavar="FILE|-", help="Write the results as JSON.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="experiment-runs",
              show_default=True, help="Where failed runs are saved as traces.")
@click.option("--baseline/--no-baseline", default=True, show_default=True,
              help="Also run the same surgeons with the script's true actions as perception.")
@click.option("--max-time", type=click.FloatRange(min=1.0), default=60.0, show_default=True,
              help="Seconds after which a run stops.")
@click.option("--lookahead-model", type=click.Path(dir_okay=False), default=None,
              help="A network trained on labels ahead (taskvet perception train --lookahead "
              "S): the MPC plans with its predicted confidence instead of holding alpha.")
@set_option
def experiment(
    spec: str, model: str, runs: int, seed: int, workers: int, dask_address: str | None,
    json_out: str | None, out_dir: str, baseline: bool, max_time: float,
    lookahead_model: str | None, sets: tuple[str, ...],
) -> None:
    """Run RUNS seeded surgeons through SPEC's closed loop with MODEL as perception.

    Per run: the ring delivered on the right target, safety, task time, states visited, UI
    and ERR entries, autonomous transitions on a misread action, clearances. The summary has
    95 % intervals; each failed run is saved in --out as a trace that 'taskvet replay SPEC
    TRACE --model MODEL' reproduces. Exit 1 when a run was unsafe.
    """
    from verify.proxy.experiment import run_experiment

    _check_dask(dask_address)
    loaded = load_spec(spec, sets)
    with _bar("experiment", runs) as bar:
        task = bar.add_task("experiment", total=runs)
        result = run_experiment(
            loaded, model, runs=runs, seed=seed, workers=workers, dask=dask_address,
            out_dir=out_dir, baseline=baseline, max_time=max_time,
            progress=lambda done, _total: bar.update(task, completed=done),
            lookahead_model=lookahead_model,
        )
    data = result.to_json()
    if json_out is not None:
        write_json(data, json_out)
    if json_out != "-":
        s = data["summary"]
        click.echo(f"{spec}: {runs} runs from seed {seed}, model {model}; "
                   f"{result.seconds:.1f} s wall time, {workers} worker(s)")
        for line in _lines(s, "network"):
            click.echo(line)
        if s["baseline"] is not None:
            for line in _lines(s["baseline"], "script (true actions, alpha 1)"):
                click.echo(line)
        sets_text = "".join(f" --set {shlex.quote(x)}" for x in sets)
        if lookahead_model is not None:
            sets_text += f" --lookahead-model {shlex.quote(lookahead_model)}"
        for r in data["runs"]:
            if r["trace"] is not None:
                click.echo(f"failed: seed {r['seed']}: taskvet replay {shlex.quote(spec)} "
                           f"{shlex.quote(r['trace'])} --model {shlex.quote(model)}{sets_text}")
    if data["summary"]["unsafe_runs"]:
        raise click.exceptions.Exit(1)


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("--users", type=click.IntRange(min=1), default=6, show_default=True,
              help="Simulated surgeons.")
@click.option("--trials", type=click.IntRange(min=1), default=8, show_default=True,
              help="Trials per user.")
@click.option("--first-user", type=click.IntRange(min=0), default=0, show_default=True,
              help="Index of the first user (surgeons apart from another data set's).")
@click.option("--first-trial", type=click.IntRange(min=0), default=0, show_default=True,
              help="Index of each user's first trial (new trials for a further round).")
@click.option("--population", type=click.Choice(sorted(_POPULATIONS)), default="training",
              show_default=True, help="Which population the surgeons come from.")
@click.option("--model", type=click.Path(dir_okay=False), default=None,
              help="A network in the loop (its own situations); default: the script's actions.")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="The data file (JSON Lines, one trial per line).")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Processes recording the trials.")
@click.option("--dask", "dask_address", metavar="ADDRESS", default=None,
              help="Record on a Dask scheduler instead (needs taskvet[dask]).")
@click.option("--max-time", type=click.FloatRange(min=1.0), default=60.0, show_default=True,
              help="Seconds after which a trial stops.")
@click.option("--max-stall", type=click.FloatRange(min=0.1), default=8.0, show_default=True,
              help="Seconds of one unchanged label after which a trial is cut.")
@set_option
def episodes(
    spec: str, users: int, trials: int, first_user: int, first_trial: int, population: str,
    model: str | None, out: str, workers: int, dask_address: str | None, max_time: float,
    max_stall: float, sets: tuple[str, ...],
) -> None:
    """Record USERS x TRIALS closed-loop episodes of SPEC as perception training data.

    Labels are the surgeon's scripted true actions; with --model the network drives the
    supervisor, so the data hold the situations its own decisions create.
    """
    from verify.proxy.experiment import record_dataset

    _check_dask(dask_address)
    loaded = load_spec(spec, sets)
    total = users * trials
    with _bar("episodes", total) as bar:
        task = bar.add_task("episodes", total=total)
        n = record_dataset(
            loaded, out, users=users, trials=trials, first_user=first_user,
            first_trial=first_trial, population=_POPULATIONS[population], model=model,
            workers=workers, dask=dask_address, max_time=max_time, max_stall=max_stall,
            progress=lambda done, _total: bar.update(task, completed=done),
        )
    click.echo(f"wrote {n} trials to {out}")
