"""taskvet tune on the bundled spec: its cells, the distinct abstractions it checks, and its
time beside a cold ``taskvet check`` at every cell, in one run.

    python bench/tune_bench.py [--spec SPEC] [--count-only | --full-only]

1. The issue's box (T_l in [0, 0.5], T_h in [0.3, 0.99], M_tol in [0, 5]): the number of cells
   and of distinct abstractions, counted without checking them (a checker called once per
   distinct abstraction: the work of a run without folding), and the seconds of the count.
2. The issue's box, tuned: cells, abstractions checked one by one, folded graphs built, cells
   the folded graphs decided, wall and CPU seconds; beside it, a lower bound on the run without
   folding: the distinct abstractions times a cold check at the shortest timer cell (checks
   grow with the timer's count), measured in the same run.
3. T_l x T_h (M_tol at the spec's value): taskvet tune, then a cold check at every cell's
   representative; the ratio of the two.
Prints the load average, since the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import time
from fractions import Fraction

from automaton import Spec, load
from verify.check.checker import Report, check
from verify.tune.axes import cells_between
from verify.tune.regions import tune_regions
from verify.tune.relations import relations, spec_at


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--spec", default="specs/pick_and_place.yaml")
    parser.add_argument("--count-only", action="store_true")
    parser.add_argument("--full-only", action="store_true")
    args = parser.parse_args()
    spec = load(args.spec)
    once = check(spec)

    def counted(_spec: Spec) -> Report:
        return once

    full = {"T_l": (Fraction(0), Fraction("0.5")), "T_h": (Fraction("0.3"), Fraction("0.99")),
            "M_tol": (Fraction(0), Fraction(5))}
    started = time.perf_counter()
    dry = tune_regions(spec, full, checker=counted)
    print(f"issue's box: {dry.cells} cells, {dry.checked} distinct abstractions "
          f"(counted in {time.perf_counter() - started:.1f} s)")
    if not args.count_only:
        started, cpu = time.perf_counter(), time.process_time()
        tuned_full = tune_regions(spec, full)
        wall, cpu = time.perf_counter() - started, time.process_time() - cpu
        started = time.perf_counter()
        check(spec_at(spec, {"M_tol": Fraction("0.05")}))
        shortest = time.perf_counter() - started
        bound = dry.checked * shortest
        print(f"issue's box tuned: {tuned_full.cells} cells, {tuned_full.checked} abstractions "
              f"checked, {tuned_full.folded} folded graphs deciding {tuned_full.widened} cells; "
              f"{wall:.1f} s wall, {cpu:.1f} s CPU (load {os.getloadavg()[0]:.1f}); without "
              f"folding at least {dry.checked} x {shortest:.2f} s = {bound:.0f} s "
              f"(ratio >= {bound / wall:.1f})")
    if not (args.count_only or args.full_only):
        box = {p: full[p] for p in ("T_l", "T_h")}
        started = time.perf_counter()
        tuning = tune_regions(spec, box)
        tuned = time.perf_counter() - started
        points = _cell_points(spec, box)
        started = time.perf_counter()
        for point in points:
            check(_at(spec, point))
        cold = time.perf_counter() - started
        print(f"T_l x T_h: {tuning.cells} cells, {tuning.checked} abstractions checked, "
              f"tune {tuned:.1f} s; a cold check at each of the {len(points)} cells {cold:.1f} s "
              f"(ratio {cold / tuned:.1f})")
    print(f"load average {os.getloadavg()[0]:.1f} (1 min)")


def _cell_points(spec: Spec, box: dict[str, tuple[Fraction, Fraction]]
                 ) -> list[dict[str, Fraction]]:
    """One representative per cell, as the tuner cuts the box."""
    rel = relations(spec, box)
    order = list(box)
    seen: list[dict[str, Fraction]] = []

    def walk(level: int, point: dict[str, Fraction]) -> None:
        if level == len(order):
            seen.append(dict(point))
            return
        p = order[level]
        lo, hi = box[p]
        for cell in cells_between(lo, hi, rel.edges[p], point):
            walk(level + 1, {**point, p: cell.representative})

    walk(0, {})
    return seen


def _at(spec: Spec, point: dict[str, Fraction]) -> Spec:
    return spec_at(spec, point)


if __name__ == "__main__":
    main()
