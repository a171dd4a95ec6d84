"""``taskvet check`` of the bundled spec: the whole command, and its mutation analysis.

    python bench/check_bench.py                       # the whole command, wall time
    python bench/check_bench.py --mutants             # + mutation analysis, shared vs scratch
    python bench/check_bench.py --mutants --baseline REV   # + the code of commit REV

1. Wall time of the whole ``taskvet check``, interpreter start included, median and best of
   several runs, beside the same run's baseline: a bare ``python -c pass``. Bar: under 1 s.
2. ``--mutants``: :func:`~verify.check.mutation.mutation_run` on the bundled spec (what
   ``taskvet check --mutants`` and ``taskvet report`` run), each in a fresh process, CPU time
   from the call (the spec loaded and checked before): mutants built from the spec's
   abstraction (the default), every mutant from scratch (``share=False``, the same code
   otherwise), and with ``--baseline REV`` the code of commit REV (extracted with ``git
   archive``); interleaved, best of ``--repeat``, with the load before and after. The runs must
   give the same JSON (scores, survivors, the result that killed each mutant). Bar: 4x.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.trees import child_words, extract, interleaved  # noqa: E402

SPEC = ROOT / "specs" / "pick_and_place.yaml"


def wall(cmd: list[str], runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        env = {**os.environ, "PYTHONPATH": str(ROOT)}  # this tree, not the installed one
        subprocess.run(cmd, cwd=ROOT, env=env, check=False, capture_output=True)
        times.append(time.perf_counter() - t0)
    return times


_CHILD = """
import hashlib, json, sys, time
from automaton import load
from verify.check.checker import check
from verify.check.mutation import mutation_run
spec = load(sys.argv[2])
t0 = time.process_time()
report = check(spec)
checked = time.process_time() - t0
t0 = time.process_time()
if sys.argv[1] == "baseline":
    run = mutation_run(spec, report)
else:
    run = mutation_run(spec, report, share=sys.argv[1] == "shared")
seconds = time.process_time() - t0
digest = hashlib.sha256(json.dumps(run.to_json(), sort_keys=True).encode()).hexdigest()
print(seconds, checked, len(run.killed), len(run.equivalent), digest[:16])
"""


def _mutation_cpu(tree: Path, mode: str) -> tuple[float, str]:
    out = child_words(tree, _CHILD, mode, str(SPEC))
    return float(out[0]), " ".join(out[1:])  # the check's CPU time, then the results


def mutation(baseline: str | None, repeat: int) -> None:
    runs: dict[str, tuple[Path, str]] = {
        "shared (default)": (ROOT, "shared"),
        "from scratch (share=False)": (ROOT, "scratch"),
    }
    with tempfile.TemporaryDirectory() as tmp:
        if baseline is not None:
            runs[f"commit {baseline}"] = (extract(baseline, Path(tmp)), "baseline")
        print("2. mutation analysis of the bundled spec (mutation_run), one core, CPU time")
        best = interleaved(runs, repeat, _mutation_cpu)
    first = best["shared (default)"][0]
    first_check = float(best["shared (default)"][1].split()[0])
    for name, (seconds, result) in best.items():
        checked, killed, equivalent, digest = result.split()
        print(
            f"   {name:28s} {seconds:7.1f} s CPU  {killed} killed, {equivalent} equivalent, "
            f"JSON {digest}  (shared is {seconds / first:.2f}x faster); its check "
            f"{float(checked):.1f} s ({float(checked) / first_check:.2f}x)"
        )
    same = len({result.split(maxsplit=1)[1] for _, result in best.values()}) == 1
    print(f"   same results: {'yes' if same else 'NO'}; bar: 4x the baseline")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mutants", action="store_true", help="also time the mutation analysis")
    ap.add_argument("--baseline", metavar="REV", help="also time the mutants of commit REV")
    ap.add_argument("--repeat", type=int, default=1, help="mutation runs each (best of)")
    args = ap.parse_args()
    check = wall([sys.executable, "-m", "verify", "check", str(SPEC)], 7)
    bare = wall([sys.executable, "-c", "pass"], 7)
    print("1. taskvet check specs/pick_and_place.yaml (whole command, wall time)")
    print(f"   median {statistics.median(check):.3f} s, best {min(check):.3f} s (bar: < 1 s)")
    print(f"   python -c pass: median {statistics.median(bare):.3f} s")
    if args.mutants:
        mutation(args.baseline, args.repeat)


if __name__ == "__main__":
    main()
