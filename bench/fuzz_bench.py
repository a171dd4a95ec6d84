"""Fuzzing benchmarks, with baselines measured in the same run.

    python bench/fuzz_bench.py                 # throughput, falsification, mutation gap
    python bench/fuzz_bench.py --quick         # smaller sizes (a smoke run)
    python bench/fuzz_bench.py --skip-mutants  # no mutation gap (the longest part)
    python bench/fuzz_bench.py --baseline REV  # also time the campaign of commit REV (repeatable)
    python bench/fuzz_bench.py --only-campaign --baseline REV --spec-of REV
                                               # every campaign on REV's bundled spec

0. The whole campaign as ``taskvet fuzz --budget N`` runs it (tables built, random traces,
   cross-checks, falsification, merging), each in a fresh process, CPU time from the call
   (imports and numba's own start-up excluded, the latter printed apart): this tree with its
   compiled loops, this tree with numpy alone (numba not used), and with ``--baseline REV``
   the code of commit REV (extracted with ``git archive``, on its own bundled spec),
   interleaved, best of ``--repeat``; with the load before and after; the tables, the batches
   and falsification apart. ``--spec-of REV``: every tree fuzzes commit REV's bundled spec
   (the same work for a baseline too old to read this tree's spec). With ``--baseline
   35de961`` and each tree on its own spec, this tree's rate scaled to the README's host
   (where that commit's campaign ran 21,035 traces/s): the bar's figure, from one run.

0b. One batch stage by stage: drawing the traces, their classes, the product walk, the
   run_batch cross-check, and the whole batch with and without the step cross-check.

1. Throughput on the bundled spec, traces of 200 ticks, all 17 monitors, one core (CPU time):
   the tables alone (the abstraction's prediction with every monitor), a whole campaign
   (generation, tables, the run_batch and step cross-checks as a campaign sizes them), and the
   baseline, a plain Python loop over ``step`` with the online
   monitors (and without them).
   Bar: 100,000 traces a second a core with all monitors.
2. Robustness-guided falsification against plain random search of the same traces, on a
   seeded bug (the low-confidence stop fires only below ``T_l - 1e-7``): traces until the
   first violation, per seed, and the ratio of the medians.
3. Mutation gap: every mutant of the bundled spec that ``taskvet check --mutants`` kills, fuzzed
   with the default campaign of 10^5 traces (stopped at the first batch that violates
   something, which is where the full campaign would first report it); the mutants it misses
   are listed with the result that killed them in ``check``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from automaton import compile, load, loads  # noqa: E402
from bench.trees import child_words, extract, interleaved, spec_of  # noqa: E402
from verify.check.mutation import mutation_run  # noqa: E402
from verify.fuzz import tracegen as tg  # noqa: E402
from verify.fuzz.campaign import (  # noqa: E402
    BATCH,
    CHECK_EVERY,
    CROSS_EVERY,
    CROSSED,
    _draw,
    _job,
    _prepared,
    _run_batch,
    fuzz,
)
from verify.fuzz.falsify import falsify, random_search  # noqa: E402
from verify.fuzz.monitor import monitors, step_all  # noqa: E402
from verify.fuzz.product import Product  # noqa: E402

SPEC = ROOT / "specs" / "pick_and_place.yaml"


def cpu(fn: object) -> float:
    t0 = time.process_time()
    fn()  # type: ignore[operator]
    return time.process_time() - t0


_CHILD = """
import importlib.util, sys, time
import numpy as np
np.seterr(all="ignore")
from automaton import load
if sys.argv[2] == "numpy":
    import automaton._kernel as k
    k.COMPILED = False
startup = 0.0
if sys.argv[2] != "numpy" and importlib.util.find_spec("numba"):
    import numba  # an import, excluded like the others
    t = time.process_time()
    numba.njit(lambda: 0)()  # numba's own start-up (its registries, LLVM), timed apart
    startup = time.process_time() - t
from importlib import import_module
try:
    campaign, falsifying = (import_module(f"verify.fuzz.{m}") for m in ("campaign", "falsify"))
except ImportError:  # an older tree's layout
    campaign, falsifying = (import_module(f"verify.{m}") for m in ("campaign", "falsify"))
spent = {"tables": 0.0, "batches": 0.0, "falsify": 0.0}
def timed(name, fn):
    def call(*args, **kwargs):
        t = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[name] += time.process_time() - t
    return call
campaign._prepared = timed("tables", campaign._prepared)  # builds once, then looks up
campaign._run_batch = timed("batches", campaign._run_batch)
falsifying.falsify = campaign.falsify = timed("falsify", falsifying.falsify)
spec = load(sys.argv[3])
t0 = time.process_time()
c = campaign.fuzz(spec, budget=int(sys.argv[1]), seed=3)
print(time.process_time() - t0, c.traces, spent["tables"], spent["batches"], spent["falsify"],
      startup)
"""


_CAMPAIGN_SPEC: list[Path] = []  # --spec-of: the one spec every tree fuzzes
README_REV, README_RATE = "35de961", 21_035  # the README's campaign of that commit, its host


def _campaign_cpu(tree: Path, n: int, mode: str) -> tuple[float, str]:
    # each tree fuzzes its own bundled spec (an older tree may not read the newer one)
    spec = _CAMPAIGN_SPEC[0] if _CAMPAIGN_SPEC else tree / SPEC.relative_to(ROOT)
    out = child_words(tree, _CHILD, str(n), mode, str(spec))
    assert int(out[1]) == n
    return float(out[0]), " ".join(out[2:])


def campaigns(n: int, baselines: list[str], repeat: int) -> None:
    runs: dict[str, tuple[Path, str]] = {
        "this tree, compiled loops": (ROOT, "compiled"),
        "this tree, numpy alone": (ROOT, "numpy"),
    }
    with tempfile.TemporaryDirectory() as tmp:
        for rev in baselines:
            into = Path(tmp) / rev
            into.mkdir()
            runs[f"commit {rev}"] = (extract(rev, into), "compiled")
        for tree, mode in runs.values():  # each tree's loops compiled into its disk cache
            _campaign_cpu(tree, BATCH, mode)
        print(f"0. whole campaign, {n:,} traces x 200 ticks, --falsify 1000, seed 3, one core")
        best = interleaved(runs, repeat, lambda tree, mode: _campaign_cpu(tree, n, mode))
    first = best["this tree, compiled loops"][0]
    for name, (seconds, parts) in best.items():
        tables, batches, falsified, startup = (float(x) for x in parts.split())
        print(
            f"   {name:26s} {seconds:6.2f} s CPU {n / seconds:9,.0f} traces/s "
            f"(this tree compiled: {seconds / first:.2f}x faster)"
        )
        print(
            f"   {'':26s} of which tables {tables:.2f} s, batches {batches:.2f} s "
            f"({n / batches:,.0f} traces/s), falsification {falsified:.2f} s; "
            f"numba's start-up before the call {startup:.2f} s"
        )
    reference = best.get(f"commit {README_REV}")
    if reference is not None and not _CAMPAIGN_SPEC:
        # The README gives commit 35de961's campaign on its host; the same run here scales
        # this tree's throughput to that host.
        host = README_RATE * reference[0] / first
        print(
            f"   on the README's host (where commit {README_REV} ran {README_RATE:,} traces/s): "
            f"this tree about {host:,.0f} traces/s"
        )
    print("   bar: 100,000 traces/s/core on the README's quiet host; >= 5x the baseline")


def throughput(n: int) -> None:
    spec = load(SPEC)
    product = Product(spec)
    plan = tg.plan(spec, product.a)
    batch = tg.generate(spec, plan, n, 200, [0, 0])
    invalid = batch.invalid != 0
    cls = product.classes(batch.arrays, invalid)
    t_tables = min(cpu(lambda: product.walk(cls)) for _ in range(3))
    t_classes = min(cpu(lambda: product.classes(batch.arrays, invalid)) for _ in range(3))
    t_gen = min(cpu(lambda: tg.generate(spec, plan, n, 200, [0, 0]).classes()) for _ in range(3))
    fuzz(spec, budget=BATCH, seed=0)  # warm the per-process cache (tables built once)
    t_campaign = cpu(lambda: fuzz(spec, budget=n, seed=0))
    sup = compile(spec)
    ms = monitors(spec)
    rows = 100
    traces = [tg.samples(spec, plan, batch, r) for r in range(rows)]

    def loop(with_monitors: bool) -> None:
        for samples in traces:
            for m in ms:
                m.reset()
            state = sup.initial()
            for sample in samples:
                state, tick = sup.step(state, sample)
                if with_monitors:
                    step_all(ms, tick, sample)

    t_loop = cpu(lambda: loop(True)) / rows
    t_bare = cpu(lambda: loop(False)) / rows
    print(f"1. throughput, {n:,} traces x 200 ticks, 17 monitors, one core (CPU time)")
    rate_tables = n / t_tables
    rate_camp = n / t_campaign
    print(
        f"   tables (supervisor + all monitors): {rate_tables:12,.0f} traces/s "
        f"({rate_tables / (1 / t_loop):,.0f}x the step loop)"
    )
    print(f"   + classes of the samples:           {n / (t_tables + t_classes):12,.0f} traces/s")
    print(f"   generation alone (classes, compiled): {n / t_gen:10,.0f} traces/s")
    print(
        f"   whole campaign (fuzz()):            {rate_camp:12,.0f} traces/s "
        f"({rate_camp / (1 / t_loop):,.0f}x the step loop)"
    )
    print(f"   baseline: loop over step + monitors: {1 / t_loop:11,.0f} traces/s")
    print(f"   baseline: loop over step alone:      {1 / t_bare:11,.0f} traces/s")
    print("   bar: 100,000 traces/s/core with all monitors")


def stages(repeat: int = 5) -> None:
    """Where one batch of a campaign spends its time, stage by stage (CPU, best of runs)."""
    spec = load(SPEC)
    job = _job(spec, 200, 3)
    _, product, _ = _prepared(job)
    batch = _draw(job, 0, BATCH)
    batch.classes()  # compiled loops loaded
    invalid = batch.invalid != 0
    cls = product.classes(batch.arrays, invalid)
    rows = np.arange(CROSSED)
    crossed = batch.values(rows)
    sup = product.sup
    sup.run_batch(crossed.arrays, valid=crossed.invalid == 0)
    parts = {
        "classes, compiled generator (Batch.classes)": lambda: _draw(job, 0, BATCH).classes(),
        "values of every trace (numpy)": lambda: _draw(job, 0, BATCH).arrays,
        "classes of those values (Product.classes)": lambda: product.classes(
            batch.arrays, invalid
        ),
        "product walk (tables)": lambda: product.walk(cls),
        f"values of {CROSSED} traces + run_batch on them": lambda: sup.run_batch(
            _draw(job, 0, BATCH).values(rows).arrays, valid=crossed.invalid == 0
        ),
        "a whole batch, no cross-check": lambda: _run_batch(job, 1, BATCH),
        "a whole batch with both cross-checks": lambda: _run_batch(job, 0, BATCH),
    }
    print(f"0b. one batch of {BATCH:,} traces x 200 ticks, CPU ms (best of {repeat})")
    print(f"   load: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    for name, fn in parts.items():
        ms = min(cpu(fn) for _ in range(repeat)) * 1000
        print(f"   {name:46s} {ms:8.1f} ms")
    print(f"   (run_batch checks one batch in {CROSS_EVERY}, step one in {CHECK_EVERY})")
    cross_check_share(job, repeat=3)


def cross_check_share(job: object, repeat: int) -> None:
    """CPU time in the run_batch and step cross-checks over 100 batches of a campaign, and
    its share of the batches' time (the bundled spec has no violating trace)."""
    import verify.fuzz.campaign as campaign

    spent = {"_batch_disagreement": 0.0, "_step_disagreement": 0.0}
    originals = {name: getattr(campaign, name) for name in spent}

    def timed(name: str) -> object:
        def call(*args: object, **kwargs: object) -> object:
            t0 = time.process_time()
            try:
                return originals[name](*args, **kwargs)
            finally:
                spent[name] += time.process_time() - t0

        return call

    def batches() -> None:
        campaign._random_batches(job=job, budget=100 * BATCH, workers=1, dask=None, progress=None)

    for name in spent:
        setattr(campaign, name, timed(name))
    try:
        total = sum(cpu(batches) for _ in range(repeat))
    finally:
        for name, fn in originals.items():
            setattr(campaign, name, fn)
    checks = sum(spent.values())
    print(
        f"   100 batches: {total / repeat:.3f} s, of which run_batch cross-checks "
        f"{spent['_batch_disagreement'] / repeat:.3f} s and step cross-checks "
        f"{spent['_step_disagreement'] / repeat:.3f} s: {checks / total:.1%} (bar: <= 10 %)"
    )


BUGS = {
    "the low-confidence stop fires only below T_l - 1e-7": (
        "    when: alpha <= T_l\n",
        "    when: alpha < T_l - 1e-7\n",
    ),
    "a reading from T_h - 1e-7 counts as confident": (
        "      alpha >= T_h and (state == I and action == A04",
        "      alpha >= T_h - 1e-7 and (state == I and action == A04",
    ),
}


def falsification(seeds: int, budget: int) -> None:
    print("2. seeded bugs: traces until the first violation (random: the same traces, uniform)")
    for title, (old, new) in BUGS.items():
        text = SPEC.read_text()
        assert old in text
        spec = loads(text.replace(old, new, 1), "seeded_bug.yaml")
        guided, plain = [], []
        print(f"   {title}")
        for seed in range(seeds):
            g = falsify(spec, budget=20_000, seed=seed)
            r = random_search(spec, budget=budget, seed=seed)
            guided.append(g.traces if g.found else float("inf"))
            plain.append(r.traces if r.found else float("inf"))
            gs, rs = ("found" if x.found else "not found" for x in (g, r))
            print(f"   seed {seed}: guided {g.traces:>9,} ({gs}), random {r.traces:>10,} ({rs})")
        found = sum(math.isfinite(x) for x in plain)
        median_random = statistics.median(plain)
        shown = format(median_random, ",.0f") if math.isfinite(median_random) else f">{budget:,}"
        ratio = min(median_random, budget) / statistics.median(guided)
        bound = "" if math.isfinite(median_random) else "at least "
        print(
            f"   median: guided {statistics.median(guided):,.0f}, random {shown} (found in "
            f"{found} of {seeds} runs): random needs {bound}{ratio:,.0f}x more traces"
        )


def mutation_gap(budget: int) -> None:
    spec = load(SPEC)
    t0 = time.perf_counter()
    run = mutation_run(spec)
    killed = {m.name: m for m in _all_mutants(spec) if m.name in set(run.killed)}
    print(
        f"3. mutation gap: {len(killed)} mutants killed by check ({time.perf_counter() - t0:.0f} s)"
    )
    missed = []
    t0 = time.perf_counter()
    for name, mutant in killed.items():
        job = _job(mutant.spec, 200, 0)
        caught = False
        for b in range(budget // BATCH):
            if _run_batch(job, b, BATCH).counts:
                caught = True
                break
        if not caught:
            missed.append(name)
    print(
        f"   fuzzed each with up to {budget:,} traces in {time.perf_counter() - t0:.0f} s: "
        f"{len(killed) - len(missed)} caught, {len(missed)} missed"
    )
    for name in missed:
        print(
            f"   missed {name}: {killed[name].description}; check killed it with "
            f"{', '.join(run.killed_by[name])}"
        )


def _all_mutants(spec: object) -> list:  # type: ignore[type-arg]
    from verify.check.mutation import mutants

    return list(mutants(spec))  # type: ignore[arg-type]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--skip-mutants", action="store_true")
    ap.add_argument(
        "--baseline",
        metavar="REV",
        action="append",
        default=[],
        help="also time the campaign of commit REV (repeatable)",
    )
    ap.add_argument("--repeat", type=int, default=2, help="campaign runs each (best of)")
    ap.add_argument("--only-campaign", action="store_true", help="section 0 only")
    ap.add_argument("--only-stages", action="store_true", help="section 0b only")
    ap.add_argument(
        "--spec-of", metavar="REV", help="every campaign on commit REV's bundled spec"
    )
    args = ap.parse_args()
    np.seterr(all="ignore")
    if args.spec_of is not None:
        _CAMPAIGN_SPEC.append(spec_of(args.spec_of, SPEC.relative_to(ROOT).as_posix()))
        print(f"every campaign on the bundled spec of commit {args.spec_of}")
    if args.only_stages:
        stages()
        return
    campaigns(20_000 if args.quick else 100_000, args.baseline, args.repeat)
    if args.only_campaign:
        return
    stages()
    throughput(20_000 if args.quick else 200_000)
    falsification(2 if args.quick else 5, 200_000 if args.quick else 5_000_000)
    if not args.skip_mutants:
        mutation_gap(10_000 if args.quick else 100_000)


if __name__ == "__main__":
    main()
