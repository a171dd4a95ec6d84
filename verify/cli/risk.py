"""``taskvet risk SPEC --error-model F`` and ``taskvet risk fit MODEL --spec SPEC --out F``."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import click

from verify.cli.options import load_spec, set_option, write_json

_BUNDLED = "specs/pick_and_place.yaml"


class _RiskGroup(click.Group):
    """``risk fit ...`` runs the fit; ``risk SPEC ...`` the analysis."""

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            return "check", self.commands["check"], args
        return super().resolve_command(ctx, args)


@click.group(cls=_RiskGroup, name="risk", invoke_without_command=False)
def risk() -> None:
    """How likely the network's errors make the supervisor do harm: the spec's risks, exact
    on the product of the supervisor with a perception error model and a task model.

    \b
    taskvet risk SPEC --error-model F [--json FILE|-] [--smc N] [--export-prism BASE]
    taskvet risk fit MODEL --spec SPEC --out F

    Exit 0 when every bound holds, 1 when one is exceeded, 2 on bad input.
    """


@risk.command(name="check", hidden=True)
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("--error-model", "error_model", required=True, type=click.Path(dir_okay=False),
              help="The error model (taskvet risk fit).")
@click.option("--json", "json_out", metavar="FILE|-", help="Write the results as JSON.")
@click.option("--smc", type=click.IntRange(min=0), default=0, show_default=True,
              help="Also simulate N tasks per risk (Clopper-Pearson 95 % intervals).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the simulation.")
@click.option("--export-prism", "prism_base", metavar="BASE",
              help="Write the product as BASE.prism and its risks as BASE.props.")
@click.option("--trace-dir", type=click.Path(file_okay=False),
              help="Write the most likely run to each exceeded risk's event as DIR/NAME.jsonl.")
@set_option
def check(
    spec: str,
    error_model: str,
    json_out: str | None,
    smc: int,
    seed: int,
    prism_base: str | None,
    trace_dir: str | None,
    sets: tuple[str, ...],
) -> None:
    """Compute SPEC's risks with the error model F."""
    from verify.risk import export_prism, load_error_model, risk_analysis
    from verify.risk.analysis import most_likely_runs

    model = load_spec(spec, sets)
    errors = load_error_model(error_model)
    result = risk_analysis(model, errors, smc_runs=smc, seed=seed)
    if prism_base is not None:
        export_prism(result.product, result.risks, prism_base)
    data: dict[str, Any] = {
        "spec": spec,
        "sha256": model.sha256,
        "error_model": {
            "path": error_model,
            "sha256": hashlib.sha256(Path(error_model).read_bytes()).hexdigest(),
        },
        "model": {
            "states": result.product.n_states,
            "transitions": result.product.n_transitions,
        },
        "seconds": round(result.seconds, 3),
        "risks": [r.to_json() for r in result.risks],
        "assumptions": _assumptions(errors),
    }
    if json_out != "-":
        _print(result, errors)
    failing = [r for r in result.risks if not r.holds]
    runs = most_likely_runs(result, float(model.period))
    for entry in data["risks"]:
        if entry["name"] in runs:
            entry["most_likely_run"] = runs[entry["name"]]
    if trace_dir is not None:
        _write_traces(runs, Path(trace_dir))
    elif runs and json_out != "-":
        click.echo("the most likely run to each exceeded risk's event: --trace-dir DIR writes "
                   "them for taskvet run (they are also in the JSON, most_likely_run)")
    if json_out is not None:
        write_json(data, json_out)
    if failing:
        raise click.exceptions.Exit(1)


def _assumptions(errors: Any) -> list[str]:
    task = errors.task
    return [
        "a task starts in the initial state and ends when the supervisor first enters a "
        "final state",
        "the surgeon's script: " + task.source,
        errors.perception_assumption()
        + f" (fitted from {errors.source.get('data', {}).get('frames', '?')} held-out frames)",
    ]


def _print(result: Any, errors: Any) -> None:
    product = result.product
    click.echo(
        f"product: {product.n_states} states, {product.n_transitions} transitions "
        f"({result.seconds:.2f} s)"
    )
    for r in result.risks:
        verdict = "holds" if r.holds else "EXCEEDED"
        value = f"{r.value:.6g}" if r.value == r.value else "n/a"
        line = f"{r.name:<28} {r.kind:<11} {value:>12}  {r.bound:<10} {verdict}"
        if r.smc is not None:
            lo, hi = r.smc.interval
            line += f"  (simulated {r.smc.estimate:.4g} in [{lo:.4g}, {hi:.4g}], {r.smc.runs} runs)"
        click.echo(line)
    for text in _assumptions(errors):
        click.echo(f"assuming {text}")


def _write_traces(runs: dict[str, list[Any]], out: Path) -> None:
    from automaton.trace import dump_samples

    out.mkdir(parents=True, exist_ok=True)
    for name, samples in runs.items():
        (out / f"{name}.jsonl").write_text(dump_samples(samples))
        click.echo(f"{name}: the most likely run to its event is {out / (name + '.jsonl')}")


@risk.command(name="fit")
@click.argument("model_path", metavar="MODEL", type=click.Path(dir_okay=False, exists=True))
@click.option("--spec", "spec", default=_BUNDLED, show_default=True,
              type=click.Path(dir_okay=False),
              help="The spec whose alpha classes (and risks) the model must resolve.")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="Where to write the error model (JSON).")
@click.option("--users", type=click.IntRange(min=1), default=6, show_default=True,
              help="Held-out users to stream.")
@click.option("--trials", type=click.IntRange(min=1), default=8, show_default=True,
              help="Trials per held-out user.")
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Seed of the held-out users' trials (default: one no training uses).")
@click.option("--data", "data", type=click.Path(dir_okay=False, exists=True),
              help="Recorded held-out trials (JSON Lines, e.g. taskvet episodes --population "
              "experiment; for a vision network a filmed data set .npz, python -m "
              "verify.proxy.camera --population experiment); default: fresh users of the "
              "synthetic generator.")
@click.option("--prior", type=click.FloatRange(min=0, min_open=True), default=1.0,
              show_default=True, help="Pseudo-counts of the Dirichlet prior per row.")
@click.option("--ending", type=click.IntRange(min=0), default=None,
              help="The last ticks of each segment with perception rows of their own (the "
              "network reads the next action before its label changes); 0: none.  "
              "[default: 4]")
@set_option
def fit(
    model_path: str,
    spec: str,
    out: str,
    users: int,
    trials: int,
    seed: int | None,
    data: str | None,
    prior: float,
    ending: int | None,
    sets: tuple[str, ...],
) -> None:
    """Fit the error model of the network MODEL from its streaming output on held-out users."""
    import torch

    from verify.risk.fit import ENDING, HELD_OUT_SEED, fit_from_network

    torch.set_num_threads(1)
    model = load_spec(spec, sets)
    digest = hashlib.sha256(Path(model_path).read_bytes()).hexdigest()
    errors = fit_from_network(
        model,
        model_path,
        seed=HELD_OUT_SEED if seed is None else seed,
        users=users,
        trials=trials,
        prior=prior,
        model_digest=digest,
        data=data,
        ending=ENDING if ending is None else ending,
    )
    errors.save(out)
    frames = errors.source.get("data", {}).get("frames", 0)
    click.echo(
        f"{out}: {len(errors.actions)} actions x {errors.n_classes} alpha classes, "
        f"fitted on {frames} held-out frames"
    )
