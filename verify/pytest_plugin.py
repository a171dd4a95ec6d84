"""``pytest --taskvet SPECS``: every property of every spec as a test item.

Registered through the ``pytest11`` entry point, so installing taskvet makes it available; it
does nothing unless ``--taskvet`` is given. Then each ``*.yaml`` / ``*.yml`` file whose first
key is ``taskvet: 1`` is collected as a spec, and each entry of its ``properties:`` becomes a
test item ``SPEC::NAME`` that

1. looks the property up in ``taskvet check``'s report (:func:`verify.check.check`, run once
   per spec) and fails, with the counterexample as a table, unless it holds;
2. for properties with a finite-trace meaning (:func:`verify.monitor.monitorable`), runs a
   short hypothesis fuzz over :func:`verify.fuzz.task_traces` (or :func:`verify.fuzz.traces`
   for specs that are not task-shaped) with the property's runtime monitor, and fails with the
   shrunk trace as a table if the executable supervisor violates it.

Each item records JUnit XML properties (``--junitxml``): ``hazard`` (one per hazard that the
property's requirement mitigates), ``requirement``, ``spec_sha256`` and ``seed``.

Options: ``--taskvet-examples N`` (fuzz traces per property, default 100, 0 for proof only),
``--taskvet-seed S`` (default 0; the same seed gives the same traces).

A spec that does not load is a collection error with its located problems, one a line.

    >>> import verify.pytest_plugin as plugin
    >>> plugin._is_spec_text("taskvet: 1\\nname: x\\n"), plugin._is_spec_text("name: x\\n")
    (True, False)
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from automaton import Spec
    from verify.check.checker import Report
    from verify.logic.properties import Property

__all__ = ["PropertyFailed", "PropertyItem", "SpecFile"]

_SPEC_HEAD = re.compile(r"^taskvet:\s*1\s*(#.*)?$", re.MULTILINE)


def _is_spec_text(text: str) -> bool:
    """Whether YAML text declares the taskvet format at the top level."""
    return _SPEC_HEAD.search(text) is not None


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("taskvet", "taskvet specs as tests")
    group.addoption(
        "--taskvet",
        action="store_true",
        default=False,
        help="collect each property of each taskvet spec (*.yaml with 'taskvet: 1') as a test",
    )
    group.addoption(
        "--taskvet-examples",
        type=int,
        default=100,
        metavar="N",
        help="fuzz traces per monitorable property (default 100; 0: proof only)",
    )
    group.addoption(
        "--taskvet-seed",
        type=int,
        default=0,
        metavar="S",
        help="seed of the fuzz traces (default 0)",
    )


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> SpecFile | None:
    if not parent.config.getoption("taskvet"):
        return None
    if file_path.suffix not in (".yaml", ".yml"):
        return None
    try:
        text = file_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    if not _is_spec_text(text):
        return None
    spec_file: SpecFile = SpecFile.from_parent(parent, path=file_path)
    return spec_file


class PropertyFailed(Exception):
    """A property of a spec does not hold; the message has the table."""


class SpecFile(pytest.File):
    """A taskvet spec; its items are its properties."""

    _spec: Spec | None = None
    _report: Report | None = None
    _unsupported: str | None = None  # why the abstraction cannot prove this spec

    def load(self) -> Spec:
        if self._spec is None:
            from automaton import load

            self._spec = load(self.path)
        return self._spec

    def report(self) -> Report | None:
        """``taskvet check`` of the spec, once for all its items; None when the exact
        abstraction cannot handle the spec (then the items fuzz only)."""
        if self._report is None and self._unsupported is None:
            from automaton import UnsupportedSpecError
            from verify.check.checker import check

            try:
                self._report = check(self.load())
            except UnsupportedSpecError as exc:
                self._unsupported = str(exc)
        return self._report

    def collect(self) -> Iterator[PropertyItem]:
        from automaton import TaskvetError
        from verify.logic.properties import parse_properties

        try:
            spec = self.load()
            properties = parse_properties(spec)
        except TaskvetError as exc:
            raise self.CollectError(str(exc)) from None
        for prop in properties:
            yield PropertyItem.from_parent(self, name=prop.name, prop=prop)


class PropertyItem(pytest.Item):
    """One property: its proof, then a short fuzz with its runtime monitor."""

    def __init__(self, *, prop: Property, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.prop = prop
        spec_file = self.parent
        assert isinstance(spec_file, SpecFile)
        self.spec_file = spec_file
        spec = spec_file.load()
        seed = int(self.config.getoption("taskvet_seed"))
        self.seed = seed
        requirement = prop.requirement
        hazards: tuple[str, ...] = ()
        if requirement is not None and requirement in spec.requirements:
            hazards = tuple(getattr(spec.requirements[requirement], "hazards", ()))
        for hazard in hazards:
            self.user_properties.append(("hazard", hazard))
        self.user_properties.append(("requirement", requirement or ""))
        self.user_properties.append(("spec_sha256", spec.sha256))
        self.user_properties.append(("seed", str(seed)))

    def runtest(self) -> None:
        spec = self.spec_file.load()
        report = self.spec_file.report()
        if report is None:
            self.user_properties.append(("proof", f"unsupported: {self.spec_file._unsupported}"))
        result = (
            None if report is None else next(r for r in report.results if r.name == self.prop.name)
        )
        if result is not None and result.status != "holds":
            text = f"{self.prop.kind} {self.prop.name} {result.status}"
            if result.message:
                text += f": {result.message}"
            cex = result.counterexample
            if cex is not None:
                text += "\n" + _table(spec, list(cex.samples), cex.loop_start)
                text += "\ntrace (taskvet run replays it):\n" + _jsonl(cex.samples)
            raise PropertyFailed(text)
        examples = int(self.config.getoption("taskvet_examples"))
        if examples <= 0:
            return
        from verify.fuzz.monitor import monitorable

        if not monitorable(self.prop):
            if report is None:
                pytest.skip(f"{self.prop.kind} has no runtime monitor and no proof for this spec")
            return
        trace = _fuzz(spec, self.prop.name, examples, self.seed)
        if trace is not None:
            proof = (
                "holds on the abstraction, but"
                if report is not None
                else f"could not be proved ({self.spec_file._unsupported}), and"
            )
            text = (
                f"{self.prop.kind} {self.prop.name} {proof} the fuzzed supervisor violates it "
                f"(seed {self.seed}) on the last tick of this trace:\n"
                + _table(spec, trace, None)
                + "\ntrace (taskvet run replays it):\n"
                + _jsonl(trace)
            )
            raise PropertyFailed(text)

    def repr_failure(
        self,
        excinfo: pytest.ExceptionInfo[BaseException],
        style: Any = None,
    ) -> str:
        if isinstance(excinfo.value, PropertyFailed):
            return f"{self.spec_file.path.name}:{self.prop.line}: {excinfo.value}"
        return str(super().repr_failure(excinfo, style=style))

    def reportinfo(self) -> tuple[Path, int, str]:
        return self.path, max(self.prop.line - 1, 0), f"{self.prop.kind}: {self.prop.name}"


class _Violated(Exception):
    pass


def _fuzz(spec: Spec, name: str, examples: int, seed: int) -> list[Any] | None:
    """A shrunk trace on whose last tick the executable violates ``name``, or None."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import seed as hypothesis_seed
    from hypothesis import strategies as st

    from automaton import UnsupportedSpecError
    from verify.fuzz.monitor import first_violation
    from verify.fuzz.strategies import task_traces, traces

    violation = first_violation(spec, name)
    strategy: st.SearchStrategy[list[Any]]
    try:
        strategy = task_traces(spec, max_ticks=120)
    except UnsupportedSpecError:
        strategy = traces(spec, max_ticks=60, invalid=True)
    failing: list[list[Any]] = []

    @hypothesis_seed(seed)
    @settings(
        max_examples=examples,
        database=None,
        derandomize=False,
        deadline=None,
        print_blob=False,
        suppress_health_check=list(HealthCheck),
    )
    @given(strategy)
    def run(trace: list[Any]) -> None:
        at = violation(trace)
        if at is not None:
            failing.append(trace[: at + 1])
            raise _Violated(name)

    try:
        run()
    except _Violated:
        return failing[-1]
    return None


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    if v is None:
        return "null"
    return str(v)


def _table(spec: Spec, samples: Sequence[Any], loop_start: int | None) -> str:
    """tick, t, inputs, state and outputs of each sample, as the supervisor runs them."""
    from automaton import BadLine, compile

    ticks = compile(spec).run(samples)
    inputs = list(spec.inputs)
    outputs = list(spec.outputs)
    header = ["tick", "t", *inputs, "state", *outputs, "note"]
    rows: list[list[str]] = []
    for sample, tick in zip(samples, ticks, strict=True):
        row = [str(tick.tick)]
        if isinstance(sample, BadLine):
            row += ["", *([""] * len(inputs))]
        else:
            row.append(_value(sample.get("t", "")))
            row += [_value(sample.get(n, spec.inputs[n].default or "")) for n in inputs]
        row.append(tick.state)
        row += [_value(tick.outputs[n]) for n in outputs]
        note = f"invalid: {tick.invalid}" if tick.invalid else (tick.transition or "")
        if loop_start is not None and tick.tick == loop_start:
            note = ("loop starts; " + note).rstrip("; ")
        row.append(note)
        rows.append(row)
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

    out = [line(header), line(["-" * w for w in widths]), *(line(r) for r in rows)]
    if loop_start is not None:
        out.append(f"(ticks {loop_start} to {len(rows) - 1} then repeat forever)")
    return "\n".join(out)


def _jsonl(samples: Sequence[Any]) -> str:
    from automaton import BadLine

    lines = []
    for s in samples:
        if isinstance(s, BadLine):
            lines.append("[]")  # not an object: an invalid line, as the BadLine was
        else:
            lines.append(json.dumps(s, separators=(", ", ": ")))
    return "\n".join(lines)
