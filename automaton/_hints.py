"""How a problem message names what the author meant and what they wrote (one rule for all)."""

from __future__ import annotations

import difflib
from collections.abc import Sequence

from ._source import Node


def closest(word: str, options: Sequence[str]) -> str | None:
    """The option ``word`` most likely misspells: the nearest by difflib, else the one that
    shares its first five letters (a long word cut short or wrongly ended)."""
    close = difflib.get_close_matches(word, list(options), n=1)
    if close:
        return close[0]
    stem = word[:5].lower()
    return next((o for o in options if len(stem) == 5 and o.lower().startswith(stem)), None)


def did_you_mean(word: str, options: Sequence[str]) -> str:
    """``"; did you mean 'x'?"`` to end a message, or ``""`` when nothing is close."""
    close = closest(word, options)
    return f"; did you mean {close!r}?" if close else ""


def show(node: Node) -> str:
    """What the author wrote, as a message says it: ``the string 'x'``, ``null``, ``a list``."""
    if node.kind != "scalar":
        return f"a {node.kind}"
    if node.value is None:
        return "null"
    if isinstance(node.value, bool):
        return f"the boolean {node.text}"
    if isinstance(node.value, str):
        return f"the string {node.value!r}"
    return f"{node.text}"
