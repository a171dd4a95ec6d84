"""Traces: JSON Lines, one sample a line.

    {"t": 0.1, "action": "A04", "alpha": 0.91, "at_goal": false, "user": "none"}

``t`` (seconds) is required and strictly increasing; every input without a default must be
present; fields starting with ``_`` are annotations and are ignored. A line that is not a JSON
object is not skipped: it is read as a :class:`~automaton.supervisor.BadLine`, which the
supervisor turns into an invalid tick, so no sample is ever dropped.

    >>> samples = list(read_lines(['{"t": 0.1, "alpha": 0.5}', '{"t": 0.2, "alpha": ']))
    >>> samples[0]
    {'t': 0.1, 'alpha': 0.5}
    >>> samples[1]
    BadLine(reason='not valid JSON: Expecting value at column 21')
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any

from .errors import TraceError
from .supervisor import BadLine

__all__ = ["dump_samples", "read_lines", "read_trace"]


class _Duplicate(ValueError):
    pass


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _Duplicate(key)
        out[key] = value
    return out


def read_lines(lines: Iterable[str]) -> Iterator[dict[str, Any] | BadLine]:
    """Parse JSON Lines: one sample (a dict) or a :class:`BadLine` per line, in order.

    Reasons do not repeat the line number: the n-th item is line n.
    """
    for raw in lines:
        line = raw.rstrip("\r\n")
        if not line.strip():
            yield BadLine("empty line (expected a JSON object)")
            continue
        try:
            value = json.loads(line, object_pairs_hook=_pairs)
        except _Duplicate as exc:
            yield BadLine(f"field {exc.args[0]!r} appears twice")
            continue
        except json.JSONDecodeError as exc:
            yield BadLine(f"not valid JSON: {exc.msg} at column {exc.colno}")
            continue
        if not isinstance(value, dict):
            kind = "a list" if isinstance(value, list) else f"{json.dumps(value)}"
            yield BadLine(f"expected a JSON object, got {kind}")
            continue
        yield value


def read_trace(source: str | Path | IO[str]) -> Iterator[dict[str, Any] | BadLine]:
    """Read a trace file (``"-"`` is standard input); see :func:`read_lines`.

    Raises :class:`~automaton.errors.TraceError` only when the file cannot be read at all.
    """
    if not isinstance(source, str | Path):
        yield from read_lines(source)
        return
    if str(source) == "-":
        yield from read_lines(sys.stdin)
        return
    path = Path(source)
    try:
        handle = path.open(encoding="utf-8", newline="")
    except OSError as exc:
        raise TraceError(f"{path}: cannot read the trace: {exc.strerror}") from None
    with handle:
        try:
            yield from read_lines(handle)
        except UnicodeDecodeError as exc:
            raise TraceError(f"{path}: the trace is not UTF-8 text (byte {exc.start})") from None


def dump_samples(samples: Iterable[Mapping[str, Any]]) -> str:
    """Samples as JSON Lines text, keys in the order given, one line each."""
    return "".join(json.dumps(dict(s), separators=(", ", ": ")) + "\n" for s in samples)
