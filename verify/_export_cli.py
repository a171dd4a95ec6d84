"""``taskvet export``: the supervisor in other tools' languages.

    taskvet export promela SPEC [-o FILE] [--set K=V]   Promela for SPIN (stdout by default)

The Promela model has one ``ltl NAME { ... }`` block per property (see :mod:`verify.promela`);
check one with ``spin -a FILE && gcc -DSAFETY -o pan pan.c && ./pan -N NAME``.
"""

from __future__ import annotations

import click

from automaton import load


def _parse_sets(values: tuple[str, ...]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in values:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise click.BadParameter(f"expected NAME=VALUE, got {item!r}", param_hint="--set")
        out[name.strip()] = value.strip()
    return out


@click.group()
def export() -> None:
    """Write SPEC's supervisor for another tool (promela)."""


@export.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option(
    "-o", "--output", "output", type=click.Path(dir_okay=False), help="Write to FILE, not stdout."
)
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="NAME=VALUE",
    help="Override a parameter of the spec (repeatable), e.g. --set T_h=0.7.",
)
def promela(spec: str, output: str | None, sets: tuple[str, ...]) -> None:
    """Write SPEC as a Promela model for SPIN, one `ltl NAME` block per property.

    Invariants are `[] ok_NAME`, reachability `[] !at_NAME` (a SPIN error is the witness),
    response and precedence `[] !bad_NAME` plus `NAME__trigger` (no error: vacuous).
    """
    from pathlib import Path

    from verify.promela import to_promela

    text = to_promela(load(spec, _parse_sets(sets)))
    if output is None:
        click.echo(text, nl=False)
    else:
        Path(output).write_text(text)
