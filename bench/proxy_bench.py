"""Benchmark of the closed-loop replay (issue 7): a 2-minute task, MPC in the loop, headless.

The task: six pick-and-place cycles of about 20 s each (A01–A08 with realistic durations, the
arm moving for most of them), separated by a perception failure (ERR), the surgeon's ack and
their command A04 in UI, which starts the next cycle from the ring where it was delivered.
First a scripted trace (no at_goal) is replayed once and the proxy's at_goal written into it —
a *recording*, which the second replay finds realisable. That recording is then timed:

* ``replay()`` in-process (spec loaded, trace read), best of 3, with the per-step cost of
  each stage (supervisor per tick, MPC per control step and per solve, physics per 10 ms
  step, recording per control step);
* the whole command ``taskvet replay SPEC TRACE`` as a subprocess, interpreter start and
  imports included, best of 3.

The ratio is simulated task time over wall-clock time (and over CPU time, which depends less on
what else the machine runs); the bar is >= 50x real time for the whole command. Rates:
supervisor 10 Hz (the spec's period), MPC 10 Hz, physics 100 Hz.

Run: ``.venv/bin/python bench/proxy_bench.py``.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "specs" / "pick_and_place.yaml"


def scripted_task(cycles: int = 6) -> list[dict[str, Any]]:
    """The 2-minute script: (action, alpha, user, seconds) phases, at 10 Hz."""
    phases: list[tuple[str, float, str, float]] = [
        ("A01", 0.9, "none", 1.0), ("A02", 0.85, "none", 0.8), ("A03", 0.9, "none", 1.0),
        ("A04", 0.92, "none", 4.0), ("A05", 0.9, "none", 1.2), ("A06", 0.88, "none", 4.2),
        ("A07", 0.9, "none", 1.2), ("A08", 0.95, "none", 4.6),
    ]
    again: list[tuple[str, float, str, float]] = [
        ("A01", 0.05, "none", 0.3), ("A01", 0.5, "ack", 0.1), ("A01", 0.5, "A04", 0.1),
        ("A04", 0.9, "none", 2.5),
    ]
    samples: list[dict[str, Any]] = []
    for c in range(cycles):
        script = phases if c == 0 else again + phases[4:]
        for action, alpha, user, seconds in script:
            for _ in range(round(seconds * 10)):
                s: dict[str, Any] = {"t": round(0.1 * (len(samples) + 1), 1), "action": action,
                                     "alpha": alpha}
                if user != "none":
                    s["user"] = user
                samples.append(s)
    while len(samples) < 1200:  # pad to 2 minutes with the last reading
        samples.append({**samples[-1], "t": round(0.1 * (len(samples) + 1), 1)})
    return samples


def main() -> None:
    from automaton import load, read_trace
    from automaton.trace import dump_samples
    from verify.proxy.replay import ReplayConfig, replay

    spec = load(SPEC)
    script = scripted_task()
    cfg = ReplayConfig(settle=0.0)
    first = replay(spec, script, seed=0, config=cfg)
    recorded = [dict(s, at_goal=r.at_goal) for s, r in zip(script, first.records, strict=False)]
    tmp = Path(tempfile.mkdtemp(prefix="proxy_bench_"))
    trace = tmp / "task.jsonl"
    trace.write_text(dump_samples(recorded))

    best, best_cpu, rep = float("inf"), float("inf"), None
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        r = replay(load(SPEC), list(read_trace(trace)), seed=0)
        dt = time.perf_counter() - t0
        best_cpu = min(best_cpu, time.process_time() - c0)
        if dt < best:
            best, rep = dt, r
    assert rep is not None
    o = rep.outcome
    sim = len(rep.records) / rep.config.mpc_hz
    n_phys = len(rep.records) * rep.config.physics_hz // rep.config.mpc_hz
    solved = sum(1 for s in rep.records if s.mpc_status != "stopped")
    tm = rep.timings

    exe = Path(sys.executable).with_name("taskvet")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "verify"]
    cli_best = cli_cpu = float("inf")
    out = ""
    for _ in range(3):
        t0 = time.perf_counter()
        u0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        res = subprocess.run([*cmd, "replay", str(SPEC), str(trace), "--json", "-"],
                             capture_output=True, text=True, cwd=ROOT, check=False)
        cli_best = min(cli_best, time.perf_counter() - t0)
        u1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cli_cpu = min(cli_cpu, u1.ru_utime - u0.ru_utime + u1.ru_stime - u0.ru_stime)
        out = res.stdout
        if res.returncode not in (0, 1):
            raise SystemExit(f"taskvet replay failed: {res.stderr.strip()}")
    cli = json.loads(out)["outcome"]

    print("proxy replay benchmark — 2-minute pick-and-place task, MPC in the loop, headless")
    print(f"  rates: supervisor {float(1 / spec.period):g} Hz, MPC {rep.config.mpc_hz} Hz "
          f"(horizon {rep.config.horizon}), physics {rep.config.physics_hz} Hz")
    print(f"  task: {sim:.1f} s simulated, {rep.ticks} ticks, {len(rep.records)} control steps "
          f"({solved} with an MPC solve), {n_phys} physics steps")
    print(f"  outcome: realisable={o.realisable}, states {' '.join(o.states_visited)}, ring "
          f"delivered={o.ring_delivered}, min clearance {1000 * o.min_clearance:.2f} mm "
          f"(between {1000 * o.min_clearance_between:.2f} mm, d_s {1000 * o.d_s:.1f}), "
          f"speed ok={o.speed_ok}, safe={o.safe}, MPC fallbacks {o.fallbacks}")
    print(f"  replay() in-process, best of 3: {best:.3f} s wall ({sim / best:.1f}x real time), "
          f"{best_cpu:.3f} s CPU ({sim / best_cpu:.1f}x)")
    print(f"  taskvet replay (subprocess, interpreter start included), best of 3: "
          f"{cli_best:.3f} s wall ({sim / cli_best:.1f}x real time), {cli_cpu:.3f} s CPU "
          f"({sim / cli_cpu:.1f}x)   bar: >= 50x")
    print("  per-step cost (best in-process run):")
    print(f"    supervisor  {1e6 * tm['supervisor'] / max(rep.ticks, 1):8.1f} us per tick"
          f"   ({tm['supervisor']:.3f} s)")
    print(f"    MPC         {1e3 * tm['mpc'] / max(len(rep.records), 1):8.3f} ms per control "
          f"step, {1e3 * tm['mpc'] / max(solved, 1):.3f} ms per solve   ({tm['mpc']:.3f} s)")
    print(f"    physics     {1e6 * tm['physics'] / max(n_phys, 1):8.1f} us per 10 ms step"
          f"   ({tm['physics']:.3f} s)")
    print(f"    recording   {1e6 * tm['recording'] / max(len(rep.records), 1):8.1f} us per "
          f"control step   ({tm['recording']:.3f} s)")
    other = best - sum(tm.values())
    print(f"    other (load, compile, trace, offline run): {other:.3f} s")
    if cli["safe"] != o.safe or cli["ring_delivered"] != o.ring_delivered:
        raise SystemExit("the command and the in-process replay disagree")


if __name__ == "__main__":
    main()
