"""Benchmark: the kinematic TiFC's streaming step now against the same step at a baseline commit.

Run: ``python bench/tifc_step_bench.py [--ref REV] [--rounds 6] [--steps 3000] [--out F.json]``

The vision networks share the kinematic stream's code (one model-file reader, one softmax from
logits to an :class:`~perception.Estimate`), so the question is whether the kinematic TiFC's
step got slower. ``git archive`` exports ``perception/`` and ``automaton/`` of ``--ref`` (by
default the commit before the vision networks) into a temporary folder; each round times the
steady-state step (``StreamingSegmenter.update``, validation included, buffer full, one torch
thread) once in a fresh interpreter on the baseline's code and once on this checkout's, in
alternating order, so both see the same load. Printed: per side the median over rounds of
p50, p95 and thread-CPU p95, and the ratios now / baseline (1.0 = unchanged). The same seeded
network and frames on both sides.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BEFORE_VISION = "a59c052^"  # the parent of the commit that added the vision networks

# Run in a fresh interpreter whose sys.path starts at the code under test; only names that
# both the baseline and this checkout have.
_WORKER = """
import json, sys, time
import numpy as np, torch
from perception import NetworkConfig
from perception._network import StreamingSegmenter, build_model
from perception.synthetic import FEATURES
torch.set_num_threads(1)
steps, kernel = int(sys.argv[1]), int(sys.argv[2])
seg = StreamingSegmenter(build_model(NetworkConfig(feature_dim=len(FEATURES), kernel=kernel),
                                     seed=0))
frames = np.random.default_rng(0).normal(size=(4096, len(FEATURES))).astype(np.float32)
def run(n):
    seg.reset()
    wall, cpu = np.empty(n), np.empty(n)
    for i in range(n):
        c0, t0 = time.thread_time(), time.perf_counter()
        est = seg.update(frames[i % len(frames)], float(i))
        wall[i], cpu[i] = time.perf_counter() - t0, time.thread_time() - c0
        assert est.valid, est.reason
    return wall * 1e3, cpu * 1e3
run(300)  # warm up
wall, cpu = run(steps)
print(json.dumps({"p50_ms": float(np.percentile(wall, 50)),
                  "p95_ms": float(np.percentile(wall, 95)),
                  "cpu_p95_ms": float(np.percentile(cpu, 95))}))
"""

_KEYS = ("p50_ms", "p95_ms", "cpu_p95_ms")


def _export(ref: str, dest: Path) -> str:
    """Extract the packages the kinematic step needs at ``ref`` into ``dest``; its commit id."""
    try:
        commit = subprocess.run(["git", "rev-parse", "--verify", f"{ref}^{{commit}}"], cwd=ROOT,
                                check=True, capture_output=True, text=True).stdout.strip()
        archive = dest / "ref.tar"
        subprocess.run(["git", "archive", "-o", str(archive), commit, "perception", "automaton"],
                       cwd=ROOT, check=True, capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", "") or exc
        sys.exit(f"tifc_step_bench: cannot export {ref!r} from the git checkout at {ROOT}: "
                 f"{str(detail).strip()}")
    with tarfile.open(archive) as tar:
        tar.extractall(dest, filter="data")
    return commit


def _time(code_root: Path, steps: int, kernel: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(code_root)}
    out = subprocess.run([sys.executable, "-c", _WORKER, str(steps), str(kernel)], env=env,
                         cwd=code_root, check=False, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"tifc_step_bench: the step failed on the code at {code_root}:\n{out.stderr}")
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def _median(rows: list[dict[str, float]]) -> dict[str, float]:
    return {k: float(np.median([r[k] for r in rows])) for k in _KEYS}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref", default=BEFORE_VISION, help="the baseline revision")
    ap.add_argument("--rounds", type=int, default=6, help="interpreter pairs")
    ap.add_argument("--steps", type=int, default=3000, help="steady steps timed per side")
    ap.add_argument("--kernel", type=int, default=10, help="H")
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = ap.parse_args()
    if args.rounds < 1 or args.steps < 20:
        ap.error("--rounds must be at least 1 and --steps at least 20")
    with tempfile.TemporaryDirectory(prefix="tifc_ref_") as tmp:
        commit = _export(args.ref, Path(tmp))
        rows: dict[str, list[dict[str, float]]] = {"baseline": [], "now": []}
        for r in range(args.rounds):
            order = [("baseline", Path(tmp)), ("now", ROOT)]
            for side, code in order if r % 2 == 0 else order[::-1]:
                rows[side].append(_time(code, args.steps, args.kernel))
    base, now = _median(rows["baseline"]), _median(rows["now"])
    result: dict[str, Any] = {
        "baseline_ref": args.ref, "baseline_commit": commit,
        "rounds": args.rounds, "steps": args.steps, "H": args.kernel,
        "baseline": base, "now": now,
        "ratio_now_over_baseline": {k: now[k] / base[k] for k in _KEYS},
        "per_round": rows,
        "load_average": list(os.getloadavg()),
    }
    text = json.dumps(result, indent=2)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
