"""Reports shared by the report tests: the bundled spec, and a copy with a seeded bug.

Each is built once per session through the public API (mutation analysis off: it takes about a
minute on the bundled spec; the CLI test runs it on a small spec), with a small fuzz budget.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from automaton import load
from tests.paths import ROOT, SPEC
from verify.report import build_report, write_report

#: The seeded bug: low confidence no longer stops the arm at alpha == T_l exactly.
BUG_OLD = "    when: alpha <= T_l\n  - name: ack_error"
BUG_NEW = "    when: alpha < T_l\n  - name: ack_error"
FUZZ_BUDGET = 300
#: The shipped network's held-out trials: closed-loop episodes of surgeons it never saw.
HELD_OUT = ROOT / "models" / "tifc_eval" / "heldout_episodes.jsonl"


def make_buggy_spec(folder: Path) -> Path:
    text = SPEC.read_text()
    assert BUG_OLD in text
    spec = folder / "buggy.yaml"
    spec.write_text(text.replace(BUG_OLD, BUG_NEW))
    (folder / "traces").mkdir(exist_ok=True)
    shutil.copy(ROOT / "specs" / "traces" / "nominal.jsonl", folder / "traces" / "nominal.jsonl")
    return spec


def build(spec: Path, out: Path, **kw: Any) -> dict[str, Any]:
    data = build_report(
        load(spec), out, command=["taskvet", "report", str(spec), "--out", str(out)],
        fuzz_budget=FUZZ_BUDGET, mutants=False, **kw,
    )
    write_report(data, out)
    return data


@contextmanager
def frozen_git() -> Iterator[None]:
    """The header's git facts held still: the shared working tree changes under the tests as
    other work is committed, and a report reads its commit and status from it."""
    from verify.report import _env

    answers = {("rev-parse", "HEAD"): "0" * 40, ("status", "--porcelain",
                                                 "--untracked-files=no"): ""}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_env, "_git", lambda *args, cwd=None: answers.get(args))
        yield


def tree(out: Path) -> dict[Path, bytes]:
    """Every file under ``out``, by relative path."""
    return {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}


@pytest.fixture(scope="session")
def buggy_run(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, Path, dict[str, Any], dict[Path, bytes]]:
    """The seeded-bug report: spec, out dir, data, and the files as written."""
    folder = tmp_path_factory.mktemp("buggy")
    spec = make_buggy_spec(folder)
    out = folder / "report"
    with frozen_git():
        data = build(spec, out)
    return spec, out, data, tree(out)


@pytest.fixture(scope="session")
def buggy(
    buggy_run: tuple[Path, Path, dict[str, Any], dict[Path, bytes]],
) -> tuple[Path, Path, dict[str, Any]]:
    """(spec, out dir, report data) of the seeded-bug spec."""
    return buggy_run[:3]


@pytest.fixture(scope="session")
def bundled(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """(out dir, report data) of the bundled spec, with the shipped perception model measured
    on the held-out closed-loop episodes it ships with (the world it was trained in)."""
    out = tmp_path_factory.mktemp("bundled") / "report"
    return out, build(SPEC, out, perception=ROOT / "models" / "tifc.pt",
                      perception_data=HELD_OUT)
