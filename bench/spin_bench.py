"""taskvet check beside SPIN on the same models, growing in M_tol and in chained task states.

    python bench/spin_bench.py            # the full grid (M_tol up to 200 ticks, 50 states)
    python bench/spin_bench.py --quick    # the two smallest sizes

Each size is a generated spec (:func:`chain_spec`, YAML text): ``n`` task states ``T0 ->
T1 -> ... -> T{n-1}`` advanced by a confident reading of the next action, an ERR state on low
confidence, a UI state after ``m`` ticks of uncertainty (``band > M_tol``), and eight properties
(five that hold, a response and a precedence among them; one invariant that fails; two
reachability questions, one of whose witnesses is ``n + m`` ticks deep). For each size the script
prints, from the same run, wall times of:

* taskvet: ``loads`` + ``check`` (every built-in check and every property);
* SPIN DFS: the whole cross-check :func:`verify.spin.spin_verdicts` with depth-first trails -
  the Promela export, ``spin -a``, two ``gcc -O2`` builds of ``pan`` (in parallel) and one
  ``pan`` run per ``ltl`` block (and ``spin -t`` for each error);
* SPIN DFS+BFS: the same, plus a breadth-first run per error for the shortest trail (what the
  tests compare taskvet's counterexamples with); each ``pan`` is capped at ``MEMLIM`` MB;

and whether the verdicts agree and taskvet's traces are no longer than SPIN's BFS trails.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from automaton import Spec, loads
from verify.check.checker import Report, check
from verify.spin import SpinVerdict, spin_verdicts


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


MEMLIM = 6000  # MB for each pan run (-DMEMLIM): the machine is shared


def _spin(spec: Spec, workdir: Path, shortest: bool) -> tuple[float, tuple[SpinVerdict, ...]]:
    """Wall time of the whole SPIN cross-check; its verdicts (empty when SPIN gave up)."""
    t0 = time.perf_counter()
    try:
        verdicts = spin_verdicts(
            spec,
            workdir,
            cflags=("-O2", f"-DMEMLIM={MEMLIM}"),
            pan_flags=("-w22",),
            shortest=shortest,
        )
    except RuntimeError:  # pan ran out of its memory limit
        verdicts = ()
    return time.perf_counter() - t0, verdicts


def _agree(report: Report, verdicts: tuple[SpinVerdict, ...], lengths: bool) -> str:
    if not verdicts:
        return f"gave up (MEMLIM {MEMLIM} MB)"
    results = {r.name: r for r in report.results}
    for v in verdicts:
        r = results[v.name]
        if v.status != r.status:
            return f"DISAGREE on {v.name}"
        steps = None if r.counterexample is None else len(r.counterexample.steps)
        if lengths and steps is not None and (v.ticks is None or steps > v.ticks):
            return f"LONGER on {v.name}"
    return "agree"


def compare(spec: Spec, workdir: Path) -> list[str]:
    """One row: taskvet's check, SPIN depth-first only, SPIN with breadth-first trails."""
    t0 = time.perf_counter()
    report = check(spec)
    t_check = time.perf_counter() - t0
    t_dfs, dfs = _spin(spec, workdir / "dfs", shortest=False)
    t_bfs, bfs = _spin(spec, workdir / "bfs", shortest=True)
    traces = "/".join(
        str(len(r.counterexample.steps))
        for r in report.results
        if r.kind != "builtin" and r.counterexample is not None
    )
    return [
        str(report.configurations),
        f"{t_check:.3f}",
        f"{t_dfs:.3f}",
        f"{t_bfs:.3f}",
        f"verdicts {_agree(report, dfs, False)}; BFS trails {_agree(report, bfs, True)}; "
        f"taskvet traces {traces} ticks",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="only the two smallest sizes")
    args = parser.parse_args()
    sizes = [(5, 20), (10, 50), (25, 100), (50, 20), (5, 200), (50, 200)]
    if args.quick:
        sizes = sizes[:2]
    print("states  M_tol  configs  taskvet s  SPIN DFS s  SPIN DFS+BFS s  notes")
    for n, m in sizes:
        t0 = time.perf_counter()
        spec = loads(chain_spec(n, m), f"chain_{n}_{m}.yaml")
        t_load = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            configs, t_check, t_dfs, t_bfs, notes = compare(spec, Path(tmp))
        t_taskvet = t_load + float(t_check)
        print(
            f"{n + 2:>6} {m:>6} {configs:>8} {t_taskvet:>10.3f} {t_dfs:>11} {t_bfs:>15}  {notes}",
            flush=True,
        )


if __name__ == "__main__":
    main()
