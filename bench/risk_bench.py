"""taskvet risk on the bundled spec beside Storm on the same product, in one run.

    python bench/risk_bench.py [--error-model models/tifc_error_model.json]

Prints the product's size; the wall time of building it (abstraction, error model and task
model) and of taskvet's exact solves (every risk of the spec); the same numbers from Storm
(stormpy, its direct elimination solver) on the PRISM export: parsing, building and checking;
the largest relative difference between the two; and the load average, since the machine is
shared.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from automaton import load
from verify.risk import export_prism, load_error_model
from verify.risk.analysis import exact_value
from verify.risk.product import build_product
from verify.risk.risks import parse_risks


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--spec", default="specs/pick_and_place.yaml")
    parser.add_argument("--error-model", default="models/tifc_error_model.json")
    args = parser.parse_args()
    spec = load(args.spec)
    model = load_error_model(args.error_model)
    risks = parse_risks(spec, model.actions)
    texts = list(dict.fromkeys(t for r in risks for t in r.atoms))
    atoms = [next(r.atoms[t] for r in risks if t in r.atoms) for t in texts]
    index = {t: k for k, t in enumerate(texts)}

    started = time.perf_counter()
    product = build_product(spec, model, atoms, texts)
    built = time.perf_counter()
    values = {r.name: exact_value(product, r, index) for r in risks}
    solved = time.perf_counter()
    print(f"load average {os.getloadavg()[0]:.2f}")
    print(f"product: {product.n_states} states, {product.n_transitions} transitions")
    print(f"taskvet: build {built - started:.3f} s, solve {solved - built:.3f} s "
          f"({len(risks)} risks)")

    from verify.risk.analysis import RiskResult
    from verify.risk.storm import METHOD, storm_values

    results = tuple(
        RiskResult(r.name, r.kind, values[r.name], "", True, None, r) for r in risks
    )
    with tempfile.TemporaryDirectory() as tmp:
        model_path, props_path = export_prism(product, results, Path(tmp) / "product")
        t0 = time.perf_counter()
        storm = storm_values(model_path, props_path)
        t1 = time.perf_counter()
    worst = 0.0
    for value, r in zip(storm, risks, strict=True):
        ours = values[r.name]
        gap = abs(value - ours)
        worst = max(worst, 0.0 if gap <= 1e-12 else gap / max(abs(ours), abs(value)))
        print(f"  {r.name:<28} taskvet {ours:.12g}  storm {value:.12g}")
    print(f"storm: parse, build and check {t1 - t0:.3f} s ({METHOD})")
    print(f"ratio storm / taskvet solve: {(t1 - t0) / max(solved - built, 1e-9):.1f}")
    print(f"largest relative difference {worst:.2e} (differences below 1e-12 count as 0)")


if __name__ == "__main__":
    main()
