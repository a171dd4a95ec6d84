"""``taskvet report SPEC --out DIR``: the safety report (see :mod:`verify.report`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from automaton.progress import progress_display
from verify.cli.options import load_spec, set_option, workers_option

PHASES = ("risk", "thresholds", "check", "mutants", "fuzz", "replay", "perception", "write")


def _read_sign_off(path: str | None) -> dict[str, Any]:
    """The ``--sign-off`` YAML as a mapping; a usage error that says what is wrong."""
    if path is None:
        return {}
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise click.BadParameter(f"cannot read {path}: {exc.strerror}",
                                 param_hint="--sign-off") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark is not None else path
        raise click.BadParameter(f"{where}: not YAML ({getattr(exc, 'problem', exc)})",
                                 param_hint="--sign-off") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise click.BadParameter(f"{path}: expected a mapping of prepared_by, reviewed_by, "
                                 "approved_by", param_hint="--sign-off")
    return data


def _pairs(items: tuple[str, ...]) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise click.BadParameter(f"expected HAZARD=LEVEL, got {item!r}",
                                     param_hint="--probability")
        out[key.strip()] = value.strip()
    return out


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option(
    "--out", "out_dir", required=True, type=click.Path(file_okay=False),
    help="Folder for report.json, index.html, junit.xml, results.sarif (and report.pdf).",
)
@click.option(
    "--fuzz-budget", type=click.IntRange(min=0), default=None, metavar="N",
    help="Traces of the fuzz campaign (default: 20000; 0: no campaign).",
)
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of fuzzing, replays and the perception benchmark.")
@click.option(
    "--perception", "perception_model", type=click.Path(dir_okay=False), default=None,
    metavar="MODEL", help="A perception model (models/tifc.pt) for the perception section.",
)
@click.option(
    "--perception-data", "perception_data", type=click.Path(dir_okay=False), default=None,
    metavar="TRIALS", help="Recorded held-out trials to measure the model on (JSON Lines of "
    "taskvet episodes, e.g. models/tifc_eval/heldout_episodes.jsonl); default: the synthetic "
    "benchmark.",
)
@click.option(
    "--error-model", "error_model", type=click.Path(dir_okay=False), default=None, metavar="F",
    help="The perception error model of the Risk section (taskvet risk fit); default: the one "
    "shipped next to --perception MODEL (models/tifc_error_model.json for models/tifc.pt).",
)
@click.option(
    "--experiment", "experiment", type=click.Path(dir_okay=False), default=None, metavar="FILE",
    help="A recorded closed-loop experiment (taskvet experiment --json FILE) to validate the "
    "risks against; without it the Risk section says 'not validated'.",
)
@click.option("--risk-smc", "risk_smc", type=click.IntRange(min=0), default=None, metavar="N",
              help="Tasks simulated per risk for its interval (default: 10000; 0: none).")
@click.option(
    "--tune", "tune", type=click.Path(dir_okay=False), default=None, metavar="FILE",
    help="A recorded taskvet tune --json FILE for the Thresholds section.",
)
@click.option(
    "--tune-param", "tune_params", multiple=True, metavar="NAME=LO:HI",
    help="Compute the Thresholds section over this box instead (repeatable; keep it small: "
    "one check per distinct abstraction).",
)
@click.option("--pdf", is_flag=True, help="Also write report.pdf (needs taskvet[report-pdf]).")
@click.option(
    "--no-mutants", "no_mutants", is_flag=True,
    help="Skip the mutation analysis (most of the report's time); the report says it was not run.",
)
@click.option(
    "--sign-off", "sign_off", type=click.Path(dir_okay=False), default=None, metavar="FILE",
    help="YAML with prepared_by / reviewed_by / approved_by: {name, role, date}; blocks not "
    "given print as blank lines to sign.",
)
@click.option("--document-id", default=None, metavar="ID",
              help="The report's document id (default: SR-<spec name>).")
@click.option("--revision", default="draft", show_default=True, help="The report's revision.")
@click.option(
    "--probability", "probabilities", multiple=True, metavar="HAZARD=LEVEL",
    help="A hazard's probability level of the spec's risk matrix (repeatable); it takes "
    "precedence over the level the computed risks give (the matrix's per_task); hazards "
    "with neither are 'not estimated'.",
)
@workers_option("Processes that judge the mutants (the same report for any number).")
@click.option("--progress/--no-progress", default=True, help="Show the progress display.")
@set_option
def report(
    spec: str,
    out_dir: str,
    fuzz_budget: int | None,
    seed: int,
    perception_model: str | None,
    perception_data: str | None,
    pdf: bool,
    no_mutants: bool,
    sign_off: str | None,
    document_id: str | None,
    revision: str,
    probabilities: tuple[str, ...],
    error_model: str | None,
    experiment: str | None,
    risk_smc: int | None,
    tune: str | None,
    tune_params: tuple[str, ...],
    workers: int,
    progress: bool,
    sets: tuple[str, ...],
) -> None:
    """Write SPEC's safety report into --out DIR.

    Runs the proofs with mutation adequacy, a fuzz campaign, runtime monitors and the proxy
    replay of the nominal run and of every counterexample (and, with --perception, the
    perception figures); writes DIR/report.json (the source of truth), DIR/index.html,
    DIR/junit.xml and DIR/results.sarif. With an error model (--error-model, or the one next
    to --perception MODEL) the spec's risks are computed, and validated against --experiment
    FILE; --tune FILE or --tune-param place the spec's values in the verdict regions. Exit 0
    when nothing is found, 1 when a property or built-in check fails, is vacuous, a fuzz trace
    violates one or a risk exceeds its bound; 2 on spec or usage errors.
    """
    from verify.report import (
        DEFAULT_FUZZ_BUDGET,
        DEFAULT_SMC_RUNS,
        ReportOptions,
        build_report,
        write_report,
    )

    model = load_spec(spec, sets)
    if perception_model is not None and not Path(perception_model).exists():
        raise click.BadParameter(f"no such file: {perception_model}", param_hint="--perception")
    if perception_data is not None:
        if perception_model is None:
            raise click.BadParameter("needs --perception MODEL", param_hint="--perception-data")
        if not Path(perception_data).exists():
            raise click.BadParameter(f"no such file: {perception_data}",
                                     param_hint="--perception-data")
    if experiment is not None and error_model is None and perception_model is None:
        raise click.BadParameter("needs an error model: --perception MODEL or --error-model F",
                                 param_hint="--experiment")
    if tune is not None and tune_params:
        raise click.BadParameter("give either a recorded tuning or a box, not both",
                                 param_hint="--tune-param")
    if pdf:
        from verify.report import require_pdf

        require_pdf()
    budget = DEFAULT_FUZZ_BUDGET if fuzz_budget is None else fuzz_budget
    command = _command_line(
        ["taskvet", "report", spec, "--out", out_dir, "--fuzz-budget", str(budget), "--seed",
         str(seed)],
        [("--perception", perception_model), ("--perception-data", perception_data),
         ("--pdf", pdf), ("--no-mutants", no_mutants), ("--sign-off", sign_off),
         ("--document-id", document_id), ("--revision", None if revision == "draft" else revision),
         ("--probability", probabilities), ("--error-model", error_model),
         ("--experiment", experiment), ("--risk-smc", None if risk_smc is None else str(risk_smc)),
         ("--tune", tune), ("--tune-param", tune_params), ("--set", sets)],
    )
    with progress_display(progress) as cb:
        options = ReportOptions(
            command=command, seed=seed, fuzz_budget=budget, perception=perception_model,
            perception_data=perception_data, mutants=not no_mutants, workers=workers,
            sets=sets, document_id=document_id, revision=revision,
            sign_off=_read_sign_off(sign_off), probabilities=_pairs(probabilities),
            error_model=error_model, experiment=experiment, tune=tune, tune_box=tune_params,
            risk_smc=DEFAULT_SMC_RUNS if risk_smc is None else risk_smc,
        )
        data = build_report(model, out_dir, options, progress=cb)
        cb("write", 0, 1)
        paths = write_report(data, out_dir, pdf=pdf)
        cb("write", 1, 1)
    for p in paths:
        click.echo(f"wrote {p}")
    _echo_summary(data)
    if data["summary"]["verdict"] != "pass":
        raise click.exceptions.Exit(1)


def _command_line(
    head: list[str], options: list[tuple[str, str | bool | tuple[str, ...] | None]]
) -> list[str]:
    """The command that makes the same report: each option given, in a fixed order."""
    out = list(head)
    for flag, value in options:
        if value is True:
            out.append(flag)
        elif isinstance(value, str):
            out += [flag, value]
        elif isinstance(value, tuple):
            for item in value:
                out += [flag, item]
    return out


def _echo_summary(data: dict[str, Any]) -> None:
    s = data["summary"]
    click.echo(
        f"{s['verdict']}: {s['properties']['holds']} hold, {s['properties']['fails']} fail, "
        f"{s['properties']['vacuous']} vacuous, {s['builtin_failing']} built-in checks fail, "
        f"{s['anomalies']} open anomalies"
    )
    risks = data.get("risks") or {}
    if risks.get("status") == "run":
        exceeded = [r["name"] for r in risks["results"] if not r["holds"]]
        click.echo(f"risks: {len(risks['results']) - len(exceeded)} within their bounds"
                   + (f", exceeded: {', '.join(exceeded)}" if exceeded else "")
                   + ("" if risks["validated"] else "; not validated against the closed loop"))
