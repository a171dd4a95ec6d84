"""How the abstraction of a product grows: ``taskvet check`` beside SPIN on a family of specs
with ``k`` interacting components (k = 1..6), from one run.

    python bench/components_bench.py            # k = 1..6
    python bench/components_bench.py --max-k 7  # one size more
    python bench/components_bench.py --quick    # k = 1..3

The family (:func:`ring_spec`, YAML text) is a token ring: ``k`` client components, each
``idle -> wait -> crit -> idle`` on its own request input ``req<i>`` (a bool), and a ring
component whose location is the holder of the token; the ring passes the token on when its
holder was idle on the tick before (``prev(c<i>.state)``), and a waiting client enters
``crit`` on the tick the ring holds the token for it (a same-tick read, so the loader orders
the ring first). Every tick draws ``2^k`` request vectors, so both methods face the same
branching. Properties: the token guards ``crit`` (an invariant that holds), the last client is
served (``leads_to`` under the assumption that every sample is valid; holds), the last
client can enter (``reachable``; holds, its witness is about ``2k`` ticks deep) and the
first never enters (an invariant that fails).

For each ``k`` the script prints, from the same run:

* taskvet: configurations, edges, and wall time of ``loads`` + ``check`` (every built-in check
  and every property);
* SPIN (one process per component): the same model written as ``k + 2`` Promela processes -
  an environment that draws the requests, one process per component taking its turn in the
  loader's order and writing its next location from the tick's old values, and a commit -
  and the wall time of ``spin -a``, one ``gcc -O2`` build and a ``pan`` run per property, with
  the states ``pan`` stored;
* SPIN (taskvet's export): :func:`verify.spin.spin_verdicts` on the flat product, the form
  the cross-checks use;

and whether the verdicts agree. The last line names the crossover: the smallest ``k`` where
SPIN on the per-component model is faster than ``taskvet check``, or that there was none.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from automaton import loads
from verify.check.checker import Report, check
from verify.spin import spin_verdicts


def ring_spec(k: int) -> str:
    """The token ring with ``k`` clients (YAML)."""
    lines = ["taskvet: 1", f"name: ring_{k}", "period: 0.1", "inputs:"]
    lines += [f"  req{i}: {{type: bool}}" for i in range(k)]
    lines += ["components:", "  ring:", "    states:"]
    lines += [f"      t{i}: {{{'initial: true' if i == 0 else ''}}}" for i in range(k)]
    lines += ["    on_invalid: t0", "    transitions:"]
    lines += [
        f"      - {{name: pass{i}, from: t{i}, to: t{(i + 1) % k}, "
        f"when: prev(c{i}.state) == idle}}"
        for i in range(k)
        if k > 1
    ]
    if k == 1:
        lines[-1] = "    transitions: []"
    for i in range(k):
        lines += [
            f"  c{i}:",
            "    states: {idle: {initial: true}, wait: {}, crit: {}}",
            "    on_invalid: idle",
            "    transitions:",
            f"      - {{name: ask, from: idle, to: wait, when: req{i}}}",
            f"      - {{name: enter, from: wait, to: crit, when: ring.state == t{i}}}",
            "      - {name: leave, from: crit, to: idle, when: true}",
        ]
    guarded = " and ".join(f"(c{i}.state == crit -> ring.state == t{i})" for i in range(k))
    valid = " and ".join(f"(req{i} == true or req{i} == false)" for i in range(k))
    last = f"c{k - 1}"
    lines += [
        "assumptions:",
        f"  - {{name: valid, ltl: 'G ({valid})'}}",
        "properties:",
        f"  - {{name: token_guards_crit, invariant: '{guarded}'}}",
        "  - name: last_is_served",
        f"    leads_to: {{if: {last}.state == wait, then: {last}.state == crit}}",
        "    assumptions: [valid]",
        f"  - {{name: last_can_enter, reachable: {last}.state == crit}}",
        "  - {name: first_never_enters, invariant: c0.state != crit}",
    ]
    return "\n".join(lines) + "\n"


def ring_promela(k: int) -> str:
    """The token ring as one Promela process per component, stepping synchronously.

    A tick is a round of turns: ``env`` draws the requests, the ring and then each client
    (the loader's order) writes its next location from the old ones (``prev``) and from the
    ring's new one (the client's same-tick read), and ``commit`` makes the new values the
    old. The claims read only committed values."""
    out = [
        "mtype = {idle, wait, crit};",
        f"mtype c[{k}] = idle; mtype nc[{k}] = idle;",
        "byte ring = 0; byte nring = 0; byte turn = 0;",
        f"bool req[{k}];",
        "active proctype env() {",
        "  do :: atomic { turn == 0 ->",
    ]
    out += [f"    if :: req[{i}] = true :: req[{i}] = false fi;" for i in range(k)]
    out += ["    turn = 1 } od", "}", "active proctype ringp() {", "  do :: atomic { turn == 1 ->"]
    out.append("    if")
    out += [
        f"    :: ring == {i} && c[{i}] == idle -> nring = {(i + 1) % k}" for i in range(k) if k > 1
    ]
    out += ["    :: else -> nring = ring", "    fi;", "    turn = 2 } od", "}"]
    for i in range(k):
        out += [
            f"active proctype client{i}() {{",
            f"  do :: atomic {{ turn == {i + 2} ->",
            "    if",
            f"    :: c[{i}] == idle && req[{i}] -> nc[{i}] = wait",
            f"    :: c[{i}] == wait && nring == {i} -> nc[{i}] = crit",
            f"    :: c[{i}] == crit -> nc[{i}] = idle",
            f"    :: else -> nc[{i}] = c[{i}]",
            "    fi;",
            f"    turn = {i + 3} }} od",
            "}",
        ]
    commit = " ".join(f"c[{i}] = nc[{i}];" for i in range(k))
    out += [
        "active proctype commit() {",
        f"  do :: atomic {{ turn == {k + 2} -> ring = nring; {commit} turn = 0 }} od",
        "}",
    ]
    guarded = " && ".join(f"(c[{i}] != crit || ring == {i})" for i in range(k))
    last = k - 1
    out += [
        f"ltl token_guards_crit {{ [] ({guarded}) }}",
        f"ltl last_is_served {{ [] (c[{last}] == wait -> <> (c[{last}] == crit)) }}",
        f"ltl last_can_enter {{ [] (c[{last}] != crit) }}",  # an error: a witness
        "ltl first_never_enters { [] (c[0] != crit) }",
    ]
    return "\n".join(out) + "\n"


_ERRORS = re.compile(r"errors: (\d+)")
_STORED = re.compile(r"([\d.e+]+) states, stored")
MEMLIM = 4000  # MB for each pan run: the machine is shared


def _shell(cmd: list[str], cwd: Path) -> str:
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)
    if done.returncode != 0 and not done.stdout:
        raise RuntimeError(f"{' '.join(cmd)} failed: {done.stderr.strip()}")
    return done.stdout + done.stderr


def spin_per_component(k: int, workdir: Path) -> tuple[float, float, dict[str, str], int]:
    """Wall times of SPIN on :func:`ring_promela` (building: ``spin -a`` and gcc; searching:
    one pan run per claim), its verdicts in taskvet's terms and the most states one run
    stored."""
    t0 = time.perf_counter()
    (workdir / "ring.pml").write_text(ring_promela(k))
    _shell(["spin", "-a", "ring.pml"], workdir)
    _shell(["gcc", "-O2", f"-DMEMLIM={MEMLIM}", "-o", "pan", "pan.c"], workdir)
    t_build = time.perf_counter() - t0
    verdicts: dict[str, str] = {}
    stored = 0
    for name in ("token_guards_crit", "last_is_served", "last_can_enter", "first_never_enters"):
        depth = 10_000
        while True:
            text = _shell(["./pan", "-a", "-N", name, f"-m{depth}", "-w20"], workdir)
            if "max search depth too small" not in text:
                break
            depth *= 10
        errors = _ERRORS.search(text)
        found = _STORED.search(text)
        if errors is None or found is None:
            raise RuntimeError(f"pan -N {name} gave no verdict:\n{text}")
        violated = int(errors.group(1)) > 0
        if name == "last_can_enter":
            verdicts[name] = "holds" if violated else "fails"
        else:
            verdicts[name] = "fails" if violated else "holds"
        stored = max(stored, int(float(found.group(1))))
    return t_build, time.perf_counter() - t0 - t_build, verdicts, stored


def spin_flat(report: Report, k: int, workdir: Path) -> tuple[float, str]:
    """Wall time of the cross-check on taskvet's own export, and whether it agrees."""
    spec = loads(ring_spec(k), f"ring_{k}.yaml")
    t0 = time.perf_counter()
    try:
        verdicts = spin_verdicts(spec, workdir, cflags=("-O2", f"-DMEMLIM={MEMLIM}"),
                                 pan_flags=("-w22",), shortest=False)
    except RuntimeError as error:
        reason = str(error).splitlines()[0].split("Error: ")[-1][:60]
        return time.perf_counter() - t0, f"gave up ({reason})"
    status = {r.name: r.status for r in report.results}
    agree = all(status[v.name] == v.status for v in verdicts)
    return time.perf_counter() - t0, "agree" if agree else "DISAGREE"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--max-k", type=int, default=6, help="the largest k (default 6)")
    parser.add_argument("--quick", action="store_true", help="k = 1..3 only")
    parser.add_argument(
        "--flat-max-k", type=int, default=6,
        help="the largest k for SPIN on taskvet's own export (default 6, where it took 4 min)",
    )
    args = parser.parse_args()
    if args.quick:
        args.max_k = 3
    if shutil.which("spin") is None or shutil.which("gcc") is None:
        raise SystemExit("components_bench needs spin and gcc (bash .ci/system-packages)")
    print(f"load average {os.getloadavg()[0]:.2f}; wall seconds from one run", flush=True)
    print(" k  configs    edges  taskvet s  SPIN build s  SPIN search s  SPIN states"
          "  SPIN/flat s  verdicts")
    faster: dict[str, list[bool]] = {"build and search": [], "search alone": []}
    flat_gave_up = False
    for k in range(1, args.max_k + 1):
        t0 = time.perf_counter()
        report = check(loads(ring_spec(k), f"ring_{k}.yaml"))
        t_taskvet = time.perf_counter() - t0
        mine = {r.name: r.status for r in report.results if r.kind != "builtin"}
        with tempfile.TemporaryDirectory() as tmp:
            t_build, t_search, theirs, stored = spin_per_component(k, Path(tmp))
        t_flat, flat = math.nan, "not tried (it gave up on a smaller k)"
        if k > args.flat_max_k:
            flat = f"not tried (--flat-max-k {args.flat_max_k})"
        elif not flat_gave_up:
            with tempfile.TemporaryDirectory() as tmp:
                t_flat, flat = spin_flat(report, k, Path(tmp))
            flat_gave_up = flat.startswith("gave up")
        agree = "agree" if theirs == mine else f"DISAGREE {mine} vs {theirs}"
        faster["build and search"].append(t_build + t_search < t_taskvet)
        faster["search alone"].append(t_search < t_taskvet)
        print(
            f"{k:>2} {report.configurations:>8} {report.edges:>8} {t_taskvet:>10.3f} "
            f"{t_build:>13.3f} {t_search:>14.3f} {stored:>12} "
            f"{'-' if math.isnan(t_flat) else f'{t_flat:.3f}':>12}  "
            f"per-process {agree}; flat {flat}",
            flush=True,
        )
    for what, rows in faster.items():
        print(f"crossover ({what}): {_crossover(rows, args.max_k)}")


def _crossover(spin_faster: list[bool], max_k: int) -> str:
    """The smallest k from which SPIN was faster at every size measured."""
    first = next((k for k in range(1, max_k + 1) if all(spin_faster[k - 1 :])), None)
    if first is None:
        return f"none up to k = {max_k} (taskvet check faster at the largest size)"
    return f"SPIN faster than taskvet check from k = {first} on"


if __name__ == "__main__":
    main()
