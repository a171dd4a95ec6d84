"""``taskvet tune SPEC``: where the parameters keep every property, exactly, over a box."""

from __future__ import annotations

from collections.abc import Mapping
from fractions import Fraction

import click

from verify.cli.options import load_spec, set_option, write_json


def _interval(name: str, lo: object, hi: object) -> str:
    from verify.tune.axes import Bound

    assert isinstance(lo, Bound) and isinstance(hi, Bound)
    left = "[" if lo.to_json(True)["lo_closed"] else "("
    right = "]" if hi.to_json(False)["hi_closed"] else ")"
    return f"{name} ∈ {left}{lo.text()}, {hi.text()}{right}"


def _point(point: Mapping[str, Fraction]) -> str:
    from verify.tune.axes import decimal

    return ", ".join(f"{p}={decimal(v)}" for p, v in point.items())


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option(
    "--param",
    "params",
    multiple=True,
    metavar="NAME=LO:HI",
    help="Tune NAME over [LO, HI] (repeatable; default: the ranges the spec's constraints give).",
)
@click.option("--json", "json_out", metavar="FILE|-", help="Write the regions as JSON.")
@set_option
def tune(spec: str, params: tuple[str, ...], json_out: str | None, sets: tuple[str, ...]) -> None:
    """Exact verdict regions of SPEC's properties and built-in checks over a box of parameters.

    Every result's regions partition the box; a bound is a decimal, another parameter, or
    dbl(X)+k: the k-th double after the nearest double of X, for a parameter compared with a
    real input (which is compared with the parameter's nearest double). Exit 0, or 2 on bad
    input.
    """
    from verify.tune.box import box_from, default_box
    from verify.tune.regions import tune_regions

    model = load_spec(spec, sets)
    notes: list[str] = []
    if params:
        box = box_from(model, params)
    else:
        box, notes = default_box(model)
    if not box:
        raise click.UsageError(
            "no parameter to tune: give --param NAME=LO:HI (the constraints bound none)"
        )
    tuning = tune_regions(model, box)
    if json_out != "-":
        for note in notes:
            click.echo(f"note: {note}")
        for result in tuning.results:
            click.echo(f"{result.name} ({result.kind})")
            for region in result.regions:
                where = "  ".join(_interval(p, lo, hi) for p, (lo, hi) in region.box.items())
                line = f"  {region.status:<8} {where}"
                if region.counterexample is not None:
                    steps = len(region.counterexample["steps"])
                    line += f"  (counterexample of {steps} ticks at {_point(region.point)})"
                click.echo(line)
        click.echo(
            f"\n{tuning.cells} cells, {tuning.checked} distinct abstractions checked, "
            f"{tuning.seconds:.2f} s"
        )
    if json_out is not None:
        write_json(tuning.to_json(), json_out)
