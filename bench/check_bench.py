"""``taskvet check`` of the bundled spec: the whole command, and its mutation analysis.

    python bench/check_bench.py                       # the whole command, wall time
    python bench/check_bench.py --mutants             # + mutation analysis, shared vs scratch
    python bench/check_bench.py --mutants --baseline REV   # + the code of commit REV
    python bench/check_bench.py --commands --baseline REV  # check --mutants, report: vs REV
    python bench/check_bench.py --skip-check --by-kind     # the mutation run per kind
    python bench/check_bench.py --skip-check --commands --baseline REV --spec-of REV
                                                      # both trees on REV's bundled spec

1. Wall time of the whole ``taskvet check``, interpreter start included, median and best of
   several runs, beside the same run's baseline: a bare ``python -c pass``. Bar: under 1 s.
2. ``--mutants``: :func:`~verify.check.mutation.mutation_run` on the bundled spec (what
   ``taskvet check --mutants`` and ``taskvet report`` run), each in a fresh process, CPU time
   from the call (the spec loaded and checked before): mutants built from the spec's
   abstraction (the default), every mutant from scratch (``share=False``, the same code
   otherwise), and with ``--baseline REV`` the code of commit REV (extracted with ``git
   archive``); interleaved, best of ``--repeat``, with the load before and after. The runs must
   give the same JSON (scores, survivors, the result that killed each mutant). Bar: 4x.
3. ``--commands``: the whole ``taskvet check SPEC --mutants --json FILE`` and ``taskvet report
   SPEC --out DIR`` as a user runs them, this tree against commit REV (``--baseline``), each
   in a fresh process, interleaved, wall and CPU time (the process and its children), best of
   ``--repeat``, the load before and after; the mutants' JSON of the two trees compared. Bars:
   ``check --mutants`` 4x, ``report`` 3x and under 30 s on the README's quiet host.
   ``--spec-of REV`` runs every section on commit REV's bundled spec instead of this tree's,
   for a baseline too old to read today's spec: the same work and results in both trees.
4. ``--by-kind``: the mutation run of this tree, CPU time per kind of mutant (from its
   progress calls), to see where the time goes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.trees import child_words, extract, interleaved, load_text, spec_of  # noqa: E402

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


_BY_KIND = """
import collections, sys, time
from automaton import load
from verify.check.checker import check
from verify.check.mutation import mutants, mutation_run
spec = load(sys.argv[1])
report = check(spec)
kinds = [m.name.split("_")[0] for m in mutants(spec)]
spent, count, last = collections.Counter(), collections.Counter(), [0.0]
def progress(done, total):
    now = time.process_time()
    if done:
        spent[kinds[done - 1]] += now - last[0]
        count[kinds[done - 1]] += 1
    last[0] = now
mutation_run(spec, report, progress=progress)
print(" ".join(f"{k}:{count[k]}:{spent[k]:.2f}" for k in spent))
"""


def by_kind() -> None:
    """CPU time of the mutation run per kind of mutant (this tree, one run)."""
    print(f"4. the mutation run by kind of mutant, CPU time (load {load_text()})")
    words = child_words(ROOT, _BY_KIND, str(SPEC))
    total = sum(float(w.split(":")[2]) for w in words)
    for w in words:
        kind, n, seconds = w.split(":")
        share = float(seconds) / total
        print(f"   {kind:9s} {int(n):4d} mutants {float(seconds):6.2f} s ({share:.0%})")
    print(f"   all                {total:6.2f} s")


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


def _command(tree: Path, args: list[str]) -> tuple[float, float]:
    """Wall and CPU time (with its children) of ``python -m verify ARGS`` run from ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "verify", *args], cwd=tree, env=env, check=True, capture_output=True
    )
    seconds = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return seconds, cpu


def _mutants_json(path: Path) -> str:
    data = json.loads(path.read_text())
    return json.dumps(data["mutants"], sort_keys=True)


def commands(baseline: str, repeat: int) -> None:
    """``check --mutants`` and ``report``, this tree against commit ``baseline``."""
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"this tree": ROOT, f"commit {baseline}": extract(baseline, Path(tmp))}
        out = Path(tmp)
        jobs = {
            "check --mutants": lambda name: [
                "check", str(SPEC), "--mutants", "--json", str(out / f"{name}.json"),
            ],
            "report": lambda name: ["report", str(SPEC), "--out", str(out / f"report-{name}")],
        }
        print("3. whole commands on the bundled spec, wall and CPU time (best of the runs)")
        print(f"   load before: {load_text()}")
        best: dict[tuple[str, str], tuple[float, float]] = {}
        for _ in range(repeat):
            for job, args in jobs.items():
                for k, (name, tree) in enumerate(trees.items()):
                    wall_s, cpu = _command(tree, args(str(k)))
                    old = best.get((job, name), (math.inf, math.inf))
                    best[(job, name)] = (min(old[0], wall_s), min(old[1], cpu))
        print(f"   load after:  {load_text()}")
        same = _mutants_json(out / "0.json") == _mutants_json(out / "1.json")
    for job in jobs:
        (w0, c0), (w1, c1) = (best[(job, name)] for name in trees)
        print(
            f"   {job:16s} this tree {w0:6.1f} s wall {c0:6.1f} s CPU;  commit {baseline} "
            f"{w1:6.1f} s wall {c1:6.1f} s CPU;  {w1 / w0:.2f}x wall, {c1 / c0:.2f}x CPU"
        )
    print(f"   same mutants JSON: {'yes' if same else 'NO'}; bars: check --mutants 4x, report 3x")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mutants", action="store_true", help="also time the mutation analysis")
    ap.add_argument("--baseline", metavar="REV", help="also time the mutants of commit REV")
    ap.add_argument("--repeat", type=int, default=1, help="mutation runs each (best of)")
    ap.add_argument(
        "--commands", action="store_true", help="check --mutants and report against --baseline"
    )
    ap.add_argument("--skip-check", action="store_true", help="leave out the plain check")
    ap.add_argument("--by-kind", action="store_true", help="the mutation run per kind")
    ap.add_argument(
        "--spec-of", metavar="REV", help="run on commit REV's bundled spec instead of this tree's"
    )
    args = ap.parse_args()
    if args.spec_of is not None:
        global SPEC
        SPEC = spec_of(args.spec_of, SPEC.relative_to(ROOT).as_posix())
        print(f"the bundled spec of commit {args.spec_of}")
    if args.commands and args.baseline is None:
        ap.error("--commands needs --baseline REV")
    if not args.skip_check:
        check = wall([sys.executable, "-m", "verify", "check", str(SPEC)], 7)
        bare = wall([sys.executable, "-c", "pass"], 7)
        print("1. taskvet check specs/pick_and_place.yaml (whole command, wall time)")
        print(f"   median {statistics.median(check):.3f} s, best {min(check):.3f} s (bar: < 1 s)")
        print(f"   python -c pass: median {statistics.median(bare):.3f} s")
    if args.mutants:
        mutation(args.baseline, args.repeat)
    if args.commands:
        commands(args.baseline, args.repeat)
    if args.by_kind:
        by_kind()

if __name__ == "__main__":
    main()
