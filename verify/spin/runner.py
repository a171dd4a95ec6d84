"""Running SPIN on the export: building the verifiers, searching each claim, and mapping
SPIN's answers back to taskvet's statuses."""

from __future__ import annotations

import re
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from automaton import Spec
from automaton.errors import TaskvetError
from verify.logic.properties import (
    Property,
    assumptions_of,
    parse_assumptions,
    parse_properties,
)
from verify.spin.model import block_names, exported
from verify.spin.render import TICK_MARK, to_promela

__all__ = ["SpinError", "SpinVerdict", "compile_pan", "spin_verdicts", "verdict_table"]


class SpinError(TaskvetError, RuntimeError):
    """SPIN, gcc or a verifier failed, or gave no verdict; the message has their output."""


Status = Literal["holds", "fails", "vacuous"]


@dataclass(frozen=True, slots=True)
class SpinVerdict:
    """SPIN's answer for one property, in taskvet's terms.

    ``ticks`` is the length of SPIN's trail in ticks (the counterexample of a failing
    invariant, response or precedence, or the witness of a reachable property), else None.
    """

    name: str
    kind: str
    status: Status
    ticks: int | None = None


def _run(cmd: Sequence[str], cwd: Path) -> str:
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)
    if done.returncode != 0 and not done.stdout:
        raise SpinError(f"{' '.join(cmd)} failed: {done.stderr.strip()}")
    return done.stdout + done.stderr


_ERRORS = re.compile(r"errors: (\d+)")


def _pan(binary: str, block: str, workdir: Path, pan_flags: Sequence[str]) -> int:
    """Run one verifier on one claim; the number of errors it found."""
    depth = 100_000
    while True:
        out = _run([f"./{binary}", "-N", block, f"-m{depth}", *pan_flags], workdir)
        if "max search depth too small" not in out:
            break
        depth *= 10
    m = _ERRORS.search(out)
    if m is None:
        raise SpinError(f"{binary} -N {block}: no verdict in its output:\n{out}")
    return int(m.group(1))


def _search(
    block: str, workdir: Path, pan_flags: Sequence[str], shortest: bool = True
) -> int | None:
    """The depth-first verdict for ``block``; on an error, the trail's length in ticks
    (counted in ``spin -t``'s replay; the breadth-first trail when ``shortest``), else None."""
    if _pan("pan_dfs", block, workdir, pan_flags) == 0:
        return None
    if (
        shortest and _pan("pan_bfs", block, workdir, pan_flags) == 0
    ):  # pragma: no cover - SPIN disagrees
        raise SpinError(f"{block}: depth-first search found an error, breadth-first none")
    replay = _run(["spin", "-t", "model.pml"], workdir)
    return sum(1 for line in replay.splitlines() if line.strip() == TICK_MARK)


def compile_pan(
    text: str, workdir: Path, cflags: Sequence[str] = ("-O2",), live: bool = False
) -> None:
    """Write ``text`` to ``workdir/model.pml``; build ``pan_dfs`` (``-DSAFETY``) and
    ``pan_bfs`` (``-DBFS -DSAFETY``, shortest trails) there, and with ``live`` ``pan_live``
    (acceptance cycles, for liveness), the compiles in parallel."""
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "model.pml").write_text(text)
    (workdir / "pan.c").unlink(missing_ok=True)
    generated = _run(["spin", "-a", "model.pml"], workdir)
    if not (workdir / "pan.c").exists():  # spin -a reports its errors on stdout
        problems = [line for line in generated.splitlines() if "Error" in line]
        raise SpinError(f"spin -a model.pml failed: {'; '.join(problems) or generated.strip()}")
    jobs = [
        subprocess.Popen(
            ["gcc", *cflags, *defs, "-o", name, "pan.c"],
            cwd=workdir,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, defs in (
            ("pan_dfs", ["-DSAFETY"]),
            ("pan_bfs", ["-DBFS", "-DSAFETY"]),
            *((("pan_live", []),) if live else ()),
        )
    ]
    for job in jobs:
        _, err = job.communicate()
        if job.returncode != 0:
            raise SpinError(f"gcc failed on pan.c: {err.strip()}")


def spin_verdicts(
    spec: Spec,
    workdir: Path,
    properties: Sequence[Property] | None = None,
    cflags: Sequence[str] = ("-O2",),
    pan_flags: Sequence[str] = ("-w20",),
    expose: bool = False,
    shortest: bool = True,
    with_assumptions: bool = False,
) -> tuple[SpinVerdict, ...]:
    """Export ``spec``, build SPIN's verifier in ``workdir`` and check every property.

    Parameters
    ----------
    spec
        A loaded spec.
    workdir
        A directory for ``model.pml``, ``pan.c``, ``pan`` and the trails.
    properties
        By default the spec's own.
    cflags
        gcc flags for ``pan.c`` besides ``-DSAFETY`` (and ``-DBFS``).
    pan_flags
        Flags for ``pan`` besides ``-N`` and ``-m`` (``-w20``: a 2**20-slot hash table).
    expose
        Export with formulas over the tick's variables (see :func:`to_promela`).
    shortest
        Find each trail breadth-first (shortest in ticks); False keeps the depth-first one
        (any length), which spares the breadth-first search its memory.
    with_assumptions
        Also check the properties under assumptions SPIN can say (see :func:`to_promela`),
        each by acceptance cycles: vacuous when no run satisfies its assumptions (or its
        trigger never holds on one that does), else as without them but on those runs only
        (no trail length).

    Each claim is first searched depth-first (atomic ticks: only configurations are
    stored); when that finds an error, the breadth-first verifier finds the shortest trail.

    Returns
    -------
    tuple of SpinVerdict
        One per exported property (:func:`exported`), in order: ``holds`` / ``fails`` /
        ``vacuous`` as ``taskvet check`` reports them, with the trail's length in ticks.
    """
    assumptions = parse_assumptions(spec)
    given = parse_properties(spec) if properties is None else properties
    props = exported(given, assumptions, with_assumptions)
    text = to_promela(spec, props, expose=expose, with_assumptions=with_assumptions)
    assumed = {p.name for p in props if assumptions_of(p, assumptions)}
    temporal = bool(assumed) or any(p.kind in ("leads_to", "ltl") for p in props)
    compile_pan(text, workdir, cflags, live=temporal)
    names = block_names(props, assumptions, with_assumptions)
    out = []
    for p in props:
        blocks = names[p.name]
        if p.name in assumed:
            out.append(_assumed_verdict(p, blocks, workdir, pan_flags))
            continue
        if len(blocks) == 2 and _search(blocks[1], workdir, pan_flags, False) is None:
            out.append(SpinVerdict(p.name, p.kind, "vacuous"))
            continue
        if p.kind in ("leads_to", "ltl"):
            # An acceptance cycle is a run that satisfies the assumptions and not the formula.
            errors = _pan("pan_live", blocks[0], workdir, [*pan_flags, "-a"])
            out.append(SpinVerdict(p.name, p.kind, "holds" if errors == 0 else "fails"))
            continue
        ticks = _search(blocks[0], workdir, pan_flags, shortest)
        if p.kind == "reachable":
            status: Status = "fails" if ticks is None else "holds"
        else:
            status = "holds" if ticks is None else "fails"
        out.append(SpinVerdict(p.name, p.kind, status, ticks))
    return tuple(out)


def _assumed_verdict(
    p: Property, blocks: tuple[str, ...], workdir: Path, pan_flags: Sequence[str]
) -> SpinVerdict:
    """A property under assumptions, each block by acceptance cycles (an error is a run
    that satisfies the assumptions and breaks the block's claim)."""

    def error(block: str) -> bool:
        return _pan("pan_live", block, workdir, [*pan_flags, "-a"]) > 0

    if not error(blocks[-1]) or (len(blocks) == 3 and not error(blocks[1])):
        return SpinVerdict(p.name, p.kind, "vacuous")
    broken = error(blocks[0])
    if p.kind == "reachable":
        return SpinVerdict(p.name, p.kind, "holds" if broken else "fails")
    return SpinVerdict(p.name, p.kind, "fails" if broken else "holds")


def verdict_table(verdicts: Iterable[SpinVerdict]) -> Mapping[str, SpinVerdict]:
    """Verdicts by property name."""
    return {v.name: v for v in verdicts}
