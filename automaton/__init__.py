"""taskvet's task automata: a YAML spec language, and the supervisor it compiles into.

    >>> from automaton import load, compile
    >>> spec = load("specs/pick_and_place.yaml")
    >>> sup = compile(spec)
    >>> reach = [{"t": t, "action": "A04", "alpha": 0.95} for t in (0.1, 0.2)]
    >>> [tick.state for tick in sup.run(reach)]
    ['I', 'GTR']

``load`` reads and validates a spec (every problem at once, as a :class:`SpecError`);
``compile`` makes it executable (above, the arm leaves home once A04 has held for ``T_conf``);
:meth:`Supervisor.step` runs one sample, :meth:`Supervisor.run` a sequence,
:meth:`Supervisor.run_batch` many traces as arrays.
This package imports nothing else of taskvet and needs only PyYAML (and numpy for batches).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from ._loader import load_text
from ._ship import shipped
from .errors import Problem, SpecError, TaskvetError, TraceError, UnsupportedSpecError
from .model import Spec
from .supervisor import BadLine, Supervisor, SupervisorState, Tick, compile
from .trace import read_trace

__all__ = [
    "BadLine",
    "Problem",
    "Spec",
    "SpecError",
    "Supervisor",
    "SupervisorState",
    "TaskvetError",
    "Tick",
    "TraceError",
    "UnsupportedSpecError",
    "compile",
    "load",
    "loads",
    "read_trace",
    "shipped",
]


def load(path: str | Path, overrides: Mapping[str, str] | None = None) -> Spec:
    """Load and validate the spec at ``path``; ``overrides`` replaces parameters (``--set``).

    Raises :class:`SpecError` listing every problem, each located as ``FILE:LINE:COL``.
    """
    from ._loader import load_file

    return load_file(path, overrides)


def loads(text: str, file: str = "<string>", overrides: Mapping[str, str] | None = None) -> Spec:
    """Load a spec from YAML text; ``file`` names it in error messages."""
    return load_text(text, file, overrides)
