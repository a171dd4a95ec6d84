"""``taskvet graph SPEC``: the automaton as Graphviz DOT."""

from __future__ import annotations

import click

from automaton.graph import to_dot
from verify.cli.options import load_spec, set_option


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@set_option
def graph(spec: str, sets: tuple[str, ...]) -> None:
    """Print SPEC's automaton as Graphviz DOT (pipe it to `dot -Tsvg`)."""
    click.echo(to_dot(load_spec(spec, sets)), nl=False)
