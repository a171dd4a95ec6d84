"""Run every benchmark in ``bench/`` in turn (``make bench``), each in its own interpreter.

    python bench/run_all.py            # everything (several minutes)
    python bench/run_all.py --quick    # the smoke sizes, where a benchmark has them
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# The ones with a --quick option.
QUICK = {"automaton_bench.py", "components_bench.py", "fuzz_bench.py"}


def main() -> int:
    quick = "--quick" in sys.argv[1:]
    failed = []
    for script in sorted(HERE.glob("*_bench.py")):
        args = [sys.executable, str(script)]
        if quick and script.name in QUICK:
            args.append("--quick")
        print(f"== {script.name}", flush=True)
        if subprocess.run(args, cwd=HERE.parent, check=False).returncode != 0:
            failed.append(script.name)
    if failed:
        print(f"failed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
