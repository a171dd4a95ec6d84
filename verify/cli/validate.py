"""``taskvet validate SPEC``: check a spec; exit 0, or its problems and exit 2."""

from __future__ import annotations

import click

from verify.cli.options import load_spec, set_option


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@set_option
def validate(spec: str, sets: tuple[str, ...]) -> None:
    """Check SPEC; print its problems (FILE:LINE:COL: message @ path) and exit 2 if any."""
    model = load_spec(spec, sets)
    click.echo(
        f"{spec}: ok ({len(model.states)} states, {len(model.transitions)} transitions, "
        f"{len(model.inputs)} inputs, {len(model.timers)} timers)"
    )
