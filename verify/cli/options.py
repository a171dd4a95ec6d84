"""Options shared by the ``taskvet`` commands."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO, TypeVar

import click

from automaton import Spec, SpecError, load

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


def workers_option(help: str) -> Callable[[F], F]:
    """``--workers N``: local worker processes, 1 by default."""
    return click.option(
        "--workers", type=click.IntRange(min=1), default=1, show_default=True, help=help
    )


def write_json(data: Any, target: str) -> None:
    """``--json FILE|-``: indented JSON to stdout (``-``) or to FILE, its folder created."""
    text = json.dumps(data, indent=2) + "\n"
    if target == "-":
        sys.stdout.write(text)
    else:
        Path(target).parent.mkdir(parents=True, exist_ok=True)
        Path(target).write_text(text)


def load_spec(spec: str, sets: Sequence[str]) -> Spec:
    """The spec at ``spec`` with the ``--set`` overrides applied; a file that looks like a
    trace gets a hint besides its errors."""
    try:
        return load(spec, parse_sets(sets))
    except SpecError:
        looks = file_looks_like(spec)
        if looks in ("JSON Lines", "a JSON array", "pretty-printed JSON"):
            click.echo(f"hint: {spec} looks like {looks}, a trace, not a spec; the spec comes "
                       "first: taskvet run SPEC TRACE", err=True)
        raise


def file_looks_like(path: str) -> str:
    """What a file seems to hold, from its first non-empty lines: "JSON Lines", "a JSON
    array", "pretty-printed JSON", "YAML" or "" (unknown, unreadable or empty)."""
    if path == "-":
        return ""
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            lines = _first_content_lines(handle, 20)
    except OSError:
        return ""
    if not lines:
        return ""
    first = lines[0]
    if first.startswith("["):
        return "a JSON array"
    if first == "{" or (first.startswith("{") and not first.endswith("}")):
        return "pretty-printed JSON"
    if first.startswith("{"):
        return "JSON Lines"
    if any(":" in x for x in lines):
        return "YAML"
    return ""


def _first_content_lines(handle: TextIO, most: int) -> list[str]:
    """Up to ``most`` stripped lines that are neither blank nor a ``#`` comment (a spec may
    open with a long comment), read from at most 50 times as many lines."""
    lines: list[str] = []
    for _, line in zip(range(50 * most), handle, strict=False):
        text = line.strip()
        if text and not text.startswith("#"):
            lines.append(text)
            if len(lines) == most:
                break
    return lines


def trace_hint(trace: str) -> str:
    """What to do with a trace none of whose first lines is a JSON object ("" if unknown)."""
    looks = file_looks_like(trace)
    if looks == "a JSON array":
        return (f"{trace} looks like a JSON array; a trace is JSON Lines, one object per "
                f"line (jq -c '.[]' {trace} > trace.jsonl)")
    if looks == "pretty-printed JSON":
        return (f"{trace} looks like pretty-printed JSON; a trace is JSON Lines, one object "
                f"per line (jq -c . {trace} > trace.jsonl)")
    if looks == "YAML":
        return (f"{trace} looks like YAML (a spec?); a trace is JSON Lines, one object per "
                "line; the spec comes first: taskvet run SPEC TRACE")
    return ""
