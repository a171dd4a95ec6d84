"""Options shared by the ``taskvet`` commands."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import click

from automaton import Spec, load

F = TypeVar("F", bound=Callable[..., Any])


def format_value(value: Any) -> str:
    """A value as the spec language writes it (``true``/``false`` for booleans)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def parse_sets(values: Sequence[str]) -> dict[str, str]:
    """``--set NAME=VALUE`` options as a mapping; a usage error for a malformed one."""
    out: dict[str, str] = {}
    for item in values:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise click.BadParameter(f"expected NAME=VALUE, got {item!r}", param_hint="--set")
        out[name.strip()] = value.strip()
    return out


def set_option(fn: F) -> F:
    """The repeatable ``--set NAME=VALUE`` option."""
    return click.option(
        "--set",
        "sets",
        multiple=True,
        metavar="NAME=VALUE",
        help="Override a parameter of the spec (repeatable), e.g. --set T_h=0.7.",
    )(fn)


def write_json(data: Any, target: str) -> None:
    """``--json FILE|-``: indented JSON to stdout (``-``) or to FILE, its folder created."""
    text = json.dumps(data, indent=2) + "\n"
    if target == "-":
        sys.stdout.write(text)
    else:
        Path(target).parent.mkdir(parents=True, exist_ok=True)
        Path(target).write_text(text)


def load_spec(spec: str, sets: Sequence[str]) -> Spec:
    """The spec at ``spec`` with the ``--set`` overrides applied."""
    return load(spec, parse_sets(sets))
