"""taskvet check beside SPIN on the same models, growing in M_tol and in chained task states.

    python bench/spin_bench.py            # the full grid (M_tol up to 200 ticks, 50 states)
    python bench/spin_bench.py --quick    # the two smallest sizes

Each size is a generated spec (:func:`chain_spec`, YAML text): ``n`` task states ``T0 ->
T1 -> ... -> T{n-1}`` advanced by a confident reading of the next action, an ERR state on low
confidence, a UI state after ``m`` ticks of uncertainty (``band > M_tol``), and seven properties
(five safety properties that hold, one that fails, two reachability questions). For each size
the script prints, from the same run:

* taskvet: wall time of ``load`` + ``check`` (every built-in check and property);
* SPIN: wall time of the whole cross-check :func:`verify.promela.spin_verdicts` - the
  Promela export, ``spin -a``, two ``gcc -O2`` builds of ``pan`` (depth-first and
  breadth-first, in parallel) and one ``pan`` run per ``ltl`` block (plus the breadth-first run
  and ``spin -t`` replay for each error), of which the export alone is shown too;

and whether the verdicts agree (and taskvet's traces are no longer than SPIN's).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from automaton import Spec, loads
from verify.check import check
from verify.promela import spin_verdicts, to_promela


def chain_spec(n: int, m: int) -> str:
    """A supervisor with ``n`` chained task states and a tolerance of ``m`` ticks (YAML)."""
    tasks = [f"T{k}" for k in range(n)]
    actions = ", ".join(f"a{k}" for k in range(n))
    lines = [
        "taskvet: 1",
        f"name: chain_{n}_{m}",
        "period: 0.1",
        f"parameters: {{T_l: 0.125, T_h: 0.6, M_tol: {m / 10}}}",
        "inputs:",
        f"  action: {{type: enum, values: [{actions}]}}",
        "  alpha: {type: real, min: 0, max: 1}",
        "  user: {type: enum, values: [none, ack, go], default: none}",
        "timers:",
        "  band: {while: T_l < alpha < T_h}",
        "outputs:",
        "  speed: {type: real, min: 0, max: 1}",
        "  busy: {type: bool}",
        "states:",
    ]
    for k, t in enumerate(tasks):
        flags = "initial: true, " if k == 0 else ("final: true, " if k == n - 1 else "")
        speed = "0" if k == 0 else "alpha"
        lines.append(f"  {t}: {{{flags}outputs: {{speed: {speed}, busy: {str(k > 0).lower()}}}}}")
    lines += [
        "  ERR: {outputs: {speed: 0, busy: hold}}",
        "  UI: {outputs: {speed: 0, busy: hold}}",
        "on_invalid: ERR",
        "transitions:",
        "  - {name: low_confidence, from: any, to: ERR, when: alpha <= T_l}",
        "  - {name: ack, from: ERR, to: UI, when: user == ack, reset: [band]}",
        "  - {name: resume, from: UI, to: T0, when: user == go, reset: [band]}",
        "  - {name: too_long, from: any, except: [ERR, UI], to: UI, when: band > M_tol}",
    ]
    for k in range(1, n):
        lines.append(
            f"  - {{name: step{k}, from: T{k - 1}, to: T{k}, "
            f'when: "alpha >= T_h and action == a{k}"}}'
        )
    order = " or ".join(f"(prev(state) == T{k - 1} and state == T{k})" for k in range(1, n))
    last = tasks[-1]
    lines += [
        "properties:",
        "  - name: low_confidence_stops",
        '    invariant: "alpha <= T_l -> state == ERR and speed == 0"',
        '  - {name: uncertainty_asks, invariant: "band > M_tol -> state in [UI, ERR]"}',
        "  - name: steps_in_order",
        "    invariant: >-",
        f"      state == prev(state) or state in [ERR, UI] or prev(state) == UI or {order}",
        "  - name: stop_at_once",
        '    response: {if: "alpha <= T_l", then: "state == ERR", within: 0}',
        "  - name: last_after_previous",
        f'    precedence: {{before: "state == T{max(n - 2, 0)}", then: "state == {last}"}}',
        f'  - {{name: never_done, invariant: "state != {last}"}}',
        f'  - {{name: done_reachable, reachable: "state == {last}"}}',
        f'  - {{name: timeout_after_done, reachable: "state == UI and prev(state) == {last}"}}',
    ]
    return "\n".join(lines) + "\n"


def compare(spec: Spec, workdir: Path) -> tuple[float, float, float, str, int]:
    """Wall times of taskvet's check, SPIN's whole cross-check and the export; the verdict."""
    t0 = time.perf_counter()
    report = check(spec)
    t_check = time.perf_counter() - t0
    t0 = time.perf_counter()
    to_promela(spec)
    t_export = time.perf_counter() - t0
    t0 = time.perf_counter()
    verdicts = spin_verdicts(spec, workdir, pan_flags=("-w22",))
    t_spin = time.perf_counter() - t0
    results = {r.name: r for r in report.results}
    ok = True
    for v in verdicts:
        r = results[v.name]
        ok &= v.status == r.status
        if r.counterexample is not None and v.ticks is not None:
            ok &= len(r.counterexample.steps) <= v.ticks
    verdict = "agree" if ok else "DISAGREE"
    traces = "/".join(str(v.ticks) for v in verdicts if v.ticks is not None)
    return (
        t_check,
        t_spin,
        t_export,
        f"{verdict} (SPIN trails {traces} ticks)",
        report.configurations,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="only the two smallest sizes")
    args = parser.parse_args()
    sizes = [(5, 20), (10, 50), (25, 100), (50, 20), (5, 200), (50, 200)]
    if args.quick:
        sizes = sizes[:2]
    print(
        f"{'states':>6} {'M_tol':>6} {'configs':>8} {'taskvet s':>10} {'SPIN s':>8} "
        f"{'(export s)':>10}  verdicts"
    )
    for n, m in sizes:
        t0 = time.perf_counter()
        spec = loads(chain_spec(n, m), f"chain_{n}_{m}.yaml")
        t_load = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            t_check, t_spin, t_export, verdict, configs = compare(spec, Path(tmp))
        print(
            f"{n + 2:>6} {m:>6} {configs:>8} {t_load + t_check:>10.3f} {t_spin:>8.3f} "
            f"{t_export:>10.3f}  {verdict}",
            flush=True,
        )


if __name__ == "__main__":
    main()
