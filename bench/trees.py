"""Code trees for benchmarks that compare this tree with another commit, in fresh processes."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def extract(rev: str, into: Path) -> Path:
    """The files of commit ``rev`` (``git archive``) in a new folder under ``into``."""
    tree = into / "baseline"
    tree.mkdir()
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    return tree


def spec_of(rev: str, relative: str = "specs/pick_and_place.yaml") -> Path:
    """Commit ``rev``'s copy of the spec at ``relative``, written to a temporary file (for
    ``--spec-of REV``: every tree run on the same spec)."""
    text = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:{relative}"],
        capture_output=True, text=True, check=True,
    ).stdout
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        f.write(text)
    return Path(f.name)


def child_words(tree: Path, code: str, *args: str) -> list[str]:
    """What ``python -c code args`` prints, split, run with ``tree`` first on the path."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()


def load_text() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def interleaved(
    runs: dict[str, tuple[Path, str]],
    repeat: int,
    measure: Callable[[Path, str], tuple[float, str]],
) -> dict[str, tuple[float, str]]:
    """Every run ``repeat`` times, interleaved (so the load falls on each alike): the best
    seconds of each and the result of that run (its parts' times are of the same run); the
    load printed before and after."""
    print(f"   load before: {load_text()}")
    best = {name: (math.inf, "") for name in runs}
    for _ in range(repeat):
        for name, (tree, mode) in runs.items():
            seconds, result = measure(tree, mode)
            if seconds < best[name][0]:
                best[name] = (seconds, result)
    print(f"   load after:  {load_text()}")
    return best
