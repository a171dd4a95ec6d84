"""``taskvet tune SPEC``: where the parameters keep every property, exactly, over a box."""

from __future__ import annotations

from collections.abc import Mapping
from fractions import Fraction
from typing import TYPE_CHECKING

import click

from verify.cli.options import load_spec, set_option, write_json

if TYPE_CHECKING:
    from verify.tune.regions import Tuning
    from verify.tune.tradeoff import TradeOff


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
@click.option(
    "--error-model",
    type=click.Path(dir_okay=False),
    help="Also compute every risk on a grid of the box (taskvet risk's error model file).",
)
@click.option(
    "--per-axis",
    type=click.IntRange(min=2),
    default=11,
    show_default=True,
    help="With --error-model: at most this many values of a duration parameter.",
)
@click.option("--json", "json_out", metavar="FILE|-", help="Write the regions as JSON.")
@click.option(
    "--plot",
    "plot_dir",
    type=click.Path(file_okay=False),
    help="Write DIR/verdicts.svg|png (and DIR/front.svg|png with --error-model).",
)
@set_option
def tune(
    spec: str,
    params: tuple[str, ...],
    error_model: str | None,
    per_axis: int,
    json_out: str | None,
    plot_dir: str | None,
    sets: tuple[str, ...],
) -> None:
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
            + (f"{tuning.widened} cells decided by {tuning.folded} folded graphs, "
               if tuning.folded else "")
            + f"{tuning.seconds:.2f} s"
        )
    data = tuning.to_json()
    trade = None
    if error_model is not None:
        from verify.risk.errormodel import load_error_model
        from verify.tune.tradeoff import trade_off

        trade = trade_off(model, box, load_error_model(error_model), per_axis=per_axis)
        data["tradeoff"] = trade.to_json()
        if json_out != "-":
            _echo_trade(trade, model.period)
    if plot_dir is not None:
        _plots(tuning, trade, plot_dir)
    if json_out is not None:
        write_json(data, json_out)


def _echo_trade(trade: TradeOff, period: Fraction) -> None:
    from verify.tune.axes import decimal

    grid = "; ".join(f"{p}: {', '.join(decimal(v) for v in vs)}" for p, vs in trade.grid.items())
    click.echo(f"\nrisks on the grid {grid} ({len(trade.settings)} settings, "
               f"{trade.seconds:.1f} s)")
    names = [r.name for r in trade.risks]
    for k in trade.front:
        s = trade.settings[k]
        values = "  ".join(f"{n}={s.values[n]:.4g}" for n in names)
        click.echo(f"  front: {_point(s.point)}  {values}")
    if trade.recommended is None:
        click.echo("no setting of the grid meets every risk bound; nothing recommended")
    else:
        s = trade.settings[trade.recommended]
        margins = ", ".join(f"{n} {m:+.4g}" for n, m in trade.margins.items())
        ticks = s.values.get(trade.objectives.get("time", ""), float("nan"))
        click.echo(f"recommended: {_point(s.point)} (expected task time "
                   f"{ticks * float(period):.2f} s); margins to the bounds: {margins}")


def _plots(tuning: Tuning, trade: TradeOff | None, plot_dir: str) -> None:
    from pathlib import Path

    from verify.tune.plots import front_plot, verdict_map

    out = Path(plot_dir)
    names = list(tuning.box)
    at = {p: _spec_value(tuning, p) for p in names}
    for suffix in ("svg", "png"):
        if len(names) >= 2:
            verdict_map(tuning, out / f"verdicts.{suffix}", x=names[0], y=names[1], at=at)
        if trade is not None:
            front_plot(trade, out / f"front.{suffix}", period=float(tuning.spec.period),
                       spec_point={p: tuning.spec.parameters[p].value for p in names})
    if len(names) < 2:
        click.echo("note: the verdict map needs two parameters in the box", err=True)


def _spec_value(tuning: Tuning, p: str) -> Fraction:
    """The spec's value of p, moved into the box when it lies outside."""
    lo, hi = tuning.box[p]
    return min(max(tuning.spec.parameters[p].value, lo), hi)
