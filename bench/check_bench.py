"""Wall time of the whole ``taskvet check`` of the bundled spec, interpreter start included.

    python bench/check_bench.py

Prints the median and best of several runs, beside the same run's baseline: a bare
``python -c pass`` (interpreter start alone). Bar: under 1 s.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TASKVET = Path(sys.executable).with_name("taskvet")


def wall(cmd: list[str], runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=ROOT, check=False, capture_output=True)
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    check = wall([str(TASKVET), "check", "specs/pick_and_place.yaml"], 7)
    bare = wall([sys.executable, "-c", "pass"], 7)
    print("taskvet check specs/pick_and_place.yaml (whole command, wall time)")
    print(f"  median {statistics.median(check):.3f} s, best {min(check):.3f} s (bar: < 1 s)")
    print(f"  python -c pass: median {statistics.median(bare):.3f} s")


if __name__ == "__main__":
    main()
