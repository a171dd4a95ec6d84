"""How a timer's long counts fold into one, so that one graph stands for every longer
timeout (read by :func:`verify.check.abstraction.build` and the tuning of thresholds)."""

from __future__ import annotations

from typing import Literal, NamedTuple

__all__ = ["Widening"]


class Widening(NamedTuple):
    """One timer's counts from ``omega`` up to the last count before its top region, folded
    into the single count ``omega``, so that one graph stands for every longer timeout.

    The supervisor must compare the timer with one count ``omega + 2`` (its top region, the
    saturation) and otherwise only with counts up to ``omega``. For a spec whose timeout is at
    any count ``c > omega + 1`` (the same spec with a longer duration), the counts below
    ``omega`` are its own, ``omega`` stands for every count in ``[omega, c - 1]`` and
    ``omega + 2`` for ``c``. ``mode``:

    * ``"over"``: from ``omega`` a tick that counts goes back to ``omega`` (the timeout not
      yet) *and* to the top (the timeout now): every run of every longer timeout is a run
      here, so what holds on all runs here holds for each of them;
    * ``"under"``: ``omega`` is never entered: the runs that never count that far, which
      every longer timeout has as they are;
    * ``"pumped"``: ``omega`` is entered, but a tick that counts keeps only a self-loop, and
      the top is reached only from a configuration with such a self-loop (where the timer can
      count on without anything else changing up to any timeout). Every edge here is an edge
      of every spec whose timeout is at a count ``c > omega + 2`` (paths are not: a
      self-loop stands for as many ticks as that timeout needs).
    """

    timer: int
    omega: int
    mode: Literal["over", "under", "pumped"]
