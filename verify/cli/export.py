"""``taskvet export``: the supervisor in other tools' languages.

    taskvet export promela SPEC [-o FILE] [--with-assumptions] [--set K=V]
                                        Promela for SPIN (stdout by default)

The Promela model has one ``ltl NAME { ... }`` block per property (see :mod:`verify.promela`);
check one with ``spin -a FILE && gcc -DSAFETY -o pan pan.c && ./pan -N NAME``.
"""

from __future__ import annotations

import click

from verify.cli.options import load_spec, set_option


@click.group()
def export() -> None:
    """Write SPEC's supervisor for another tool (promela)."""


@export.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option(
    "-o", "--output", "output", type=click.Path(dir_okay=False), help="Write to FILE, not stdout."
)
@click.option(
    "--with-assumptions",
    "with_assumptions",
    is_flag=True,
    help="Also export the properties checked under assumptions, each claim implied by them "
    "(search with pan -a; SPIN's translation of some fairness formulas takes minutes).",
)
@set_option
def promela(
    spec: str, output: str | None, with_assumptions: bool, sets: tuple[str, ...]
) -> None:
    """Write SPEC as a Promela model for SPIN, one `ltl NAME` block per property.

    Invariants are `[] ok_NAME`, reachability `[] !at_NAME` (a SPIN error is the witness),
    response and precedence `[] !bad_NAME` plus `NAME__trigger` (no error: vacuous). With
    --with-assumptions a property under assumptions A has `A -> claim` blocks and
    `NAME__assumed` (`!A`: no error, no run satisfies them).
    """
    from pathlib import Path

    from verify.spin import to_promela

    text = to_promela(load_spec(spec, sets), with_assumptions=with_assumptions)
    if output is None:
        click.echo(text, nl=False)
    else:
        Path(output).write_text(text)
