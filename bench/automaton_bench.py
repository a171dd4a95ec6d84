"""Benchmarks of the compiled supervisor, with baselines measured in the same run.

    python bench/automaton_bench.py            # everything, printed as a table
    python bench/automaton_bench.py --quick    # smaller sizes (a smoke run)

1. ``Supervisor.step`` against the same automaton written with pytransitions (the
   ``transitions`` package), both validating each sample, counting the band timer and
   computing outputs, over the same traces; the states they reach are checked equal.
2. ``Supervisor.run_batch`` on 10,000 traces x 1,000 ticks: sample-steps per second, the
   ratio to a Python loop over ``step``, and the peak memory it allocates beyond its inputs
   and result (tracemalloc sees numpy's buffers).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from automaton import analysis, compile, load  # noqa: E402
from automaton._batch import BatchRunner  # noqa: E402  (the numpy walk, for the baseline)

SPEC = ROOT / "specs" / "pick_and_place.yaml"
ACTIONS = [f"A0{k}" for k in range(1, 9)]
USERS = ["none", "ack", *ACTIONS]


def make_arrays(n: int, length: int, seed: int) -> dict[str, np.ndarray]:
    """Traces that wander through the task: confident stretches, band, dropouts, commands."""
    rng = np.random.default_rng(seed)
    level = rng.choice([0.95, 0.75, 0.4, 0.1], size=(n, length), p=[0.45, 0.25, 0.25, 0.05])
    hold = rng.random((n, length)) < 0.9
    for j in range(1, length):  # confidence comes in runs
        level[:, j] = np.where(hold[:, j], level[:, j - 1], level[:, j])
    alpha = np.clip(level + rng.normal(0, 0.03, (n, length)), 0.0, 1.0)
    action = np.minimum(np.cumsum(rng.random((n, length)) < 0.03, axis=1) + 3, 7)
    action = np.where(rng.random((n, length)) < 0.05, rng.integers(0, 8, (n, length)), action)
    return {
        "alpha": alpha,
        "action": action.astype(np.int64),
        "at_goal": rng.random((n, length)) < 0.3,
        "user": rng.choice(10, (n, length), p=[0.9, 0.04] + [0.0075] * 8),
    }


def samples(arrays: dict[str, np.ndarray], row: int) -> list[dict[str, Any]]:
    out = []
    for j in range(arrays["alpha"].shape[1]):
        out.append(
            {
                "t": 0.1 * (j + 1),
                "action": ACTIONS[arrays["action"][row, j]],
                "alpha": float(arrays["alpha"][row, j]),
                "at_goal": bool(arrays["at_goal"][row, j]),
                "user": USERS[arrays["user"][row, j]],
            }
        )
    return out


class PyTransitionsSupervisor:
    """pick_and_place written with pytransitions the way its documentation suggests.

    One ``tick`` trigger carries the sample; ``prepare_event`` counts the band timer,
    conditions are model methods named by string, ``finalize_event`` sets the outputs, and an
    invalid sample goes to ERR, as taskvet does.
    """

    T_l, T_h, M_tol, period = 0.125, 0.6, 2.0, 0.1
    OUTPUTS: ClassVar[dict[str, tuple[Any, Any, Any]]] = {
        "I": ("none", "open", 0.0),
        "GTR": ("ring", "open", None),
        "G": ("ring", "closed", 0.0),
        "GTT": ("target", "closed", None),
        "R": ("target", "open", 0.0),
        "End": ("home", "open", None),
        "ERR": (None, None, 0.0),
        "UI": (None, None, 0.0),
    }
    UI_TARGETS: ClassVar[list[tuple[str, str]]] = [
        ("user_idle", "I"),
        ("user_A04", "GTR"),
        ("user_A05", "G"),
        ("user_A06", "GTT"),
        ("user_A07", "R"),
        ("user_A08", "End"),
    ]
    AUTONOMOUS: ClassVar[list[tuple[str, str, str]]] = [
        ("I", "GTR", "go_A04"),
        ("GTR", "G", "go_A05_at_goal"),
        ("G", "GTT", "go_A06"),
        ("GTT", "R", "go_A07_at_goal"),
        ("R", "End", "go_A08"),
    ]

    def __init__(self) -> None:
        from transitions import Machine

        self.band = 0
        self.last_t = -math.inf
        self.goal, self.gripper, self.speed = "none", "open", 0.0
        rows: list[dict[str, Any]] = [
            {"trigger": "tick", "source": "*", "dest": "ERR", "conditions": "low_confidence"},
            {
                "trigger": "tick",
                "source": "ERR",
                "dest": "UI",
                "conditions": "user_ack",
                "after": "reset_band",
            },
        ]
        rows += [
            {
                "trigger": "tick",
                "source": "UI",
                "dest": dest,
                "conditions": cond,
                "after": "reset_band",
            }
            for cond, dest in self.UI_TARGETS
        ]
        rows.append(
            {
                "trigger": "tick",
                "source": ["I", "GTR", "G", "GTT", "R", "End"],
                "dest": "UI",
                "conditions": "uncertain_too_long",
            }
        )
        rows += [
            {"trigger": "tick", "source": src, "dest": dest, "conditions": cond}
            for src, dest, cond in self.AUTONOMOUS
        ]
        rows.append({"trigger": "invalid", "source": "*", "dest": "ERR", "after": "reset_band"})
        self.machine = Machine(
            model=self,
            states=list(self.OUTPUTS),
            transitions=rows,
            initial="I",
            auto_transitions=False,
            ignore_invalid_triggers=True,
            prepare_event="count_band",
            finalize_event="update_outputs",
        )

    # conditions
    def low_confidence(self, sample: dict[str, Any]) -> bool:
        return bool(sample["alpha"] <= self.T_l)

    def user_ack(self, sample: dict[str, Any]) -> bool:
        return bool(sample["user"] == "ack")

    def user_idle(self, sample: dict[str, Any]) -> bool:
        return sample["user"] in ("A01", "A02", "A03")

    def user_A04(self, sample: dict[str, Any]) -> bool:
        return bool(sample["user"] == "A04")

    def user_A05(self, sample: dict[str, Any]) -> bool:
        return bool(sample["user"] == "A05")

    def user_A06(self, sample: dict[str, Any]) -> bool:
        return bool(sample["user"] == "A06")

    def user_A07(self, sample: dict[str, Any]) -> bool:
        return bool(sample["user"] == "A07")

    def user_A08(self, sample: dict[str, Any]) -> bool:
        return bool(sample["user"] == "A08")

    def uncertain_too_long(self, sample: dict[str, Any]) -> bool:
        return round(self.band * self.period, 9) > self.M_tol

    def confident(self, sample: dict[str, Any], action: str) -> bool:
        return bool(sample["alpha"] >= self.T_h and sample["action"] == action)

    def go_A04(self, sample: dict[str, Any]) -> bool:
        return self.confident(sample, "A04")

    def go_A05_at_goal(self, sample: dict[str, Any]) -> bool:
        return self.confident(sample, "A05") and bool(sample["at_goal"])

    def go_A06(self, sample: dict[str, Any]) -> bool:
        return self.confident(sample, "A06")

    def go_A07_at_goal(self, sample: dict[str, Any]) -> bool:
        return self.confident(sample, "A07") and bool(sample["at_goal"])

    def go_A08(self, sample: dict[str, Any]) -> bool:
        return self.confident(sample, "A08")

    # callbacks
    def count_band(self, sample: dict[str, Any] | None = None) -> None:
        if sample is not None:
            self.band = self.band + 1 if self.T_l < sample["alpha"] < self.T_h else 0

    def reset_band(self, sample: dict[str, Any] | None = None) -> None:
        self.band = 0

    def update_outputs(self, sample: dict[str, Any] | None = None) -> None:
        goal, gripper, speed = self.OUTPUTS[self.state]  # type: ignore[attr-defined]
        self.goal = goal or self.goal
        self.gripper = gripper or self.gripper
        self.speed = sample["alpha"] if speed is None and sample is not None else speed or 0.0

    def step(self, sample: dict[str, Any]) -> str:
        sample = {"at_goal": False, "user": "none", **sample}
        ok = (
            isinstance(sample.get("t"), float)
            and sample["t"] > self.last_t
            and isinstance(sample.get("alpha"), float)
            and 0.0 <= sample["alpha"] <= 1.0
            and sample.get("action") in ACTIONS
            and sample["user"] in USERS
            and isinstance(sample["at_goal"], bool)
            and len(sample) == 5
        )
        if ok:
            self.last_t = sample["t"]
            self.tick(sample)  # type: ignore[attr-defined]  # added by Machine
        else:
            self.invalid()  # type: ignore[attr-defined]
        return str(self.state)  # type: ignore[attr-defined]


def best_of(fn: Any, repeat: int) -> float:
    """The least CPU time of this process over ``repeat`` runs (robust to a busy machine)."""
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def bench_step(n: int, length: int) -> None:
    sup = compile(load(SPEC))
    arrays = make_arrays(n, length, seed=1)
    traces = [samples(arrays, r) for r in range(n)]

    def taskvet_run() -> list[list[str]]:
        out = []
        for trace in traces:
            state = sup.initial()
            row = []
            for sample in trace:
                state, tick = sup.step(state, sample)
                row.append(tick.state)
            out.append(row)
        return out

    def pytransitions_run() -> list[list[str]]:
        out = []
        for trace in traces:
            machine = PyTransitionsSupervisor()
            out.append([machine.step(sample) for sample in trace])
        return out

    ours, theirs = taskvet_run(), pytransitions_run()
    agree = sum(
        a == b for x, y in zip(ours, theirs, strict=True) for a, b in zip(x, y, strict=True)
    )
    t_ours = best_of(taskvet_run, 5)
    t_theirs = best_of(pytransitions_run, 5)
    steps = n * length
    print(
        f"step, {n} traces x {length} ticks of {SPEC.name} (states agree on "
        f"{agree}/{steps} samples)"
    )
    print(f"  taskvet step       {1e6 * t_ours / steps:8.2f} us/sample")
    print(f"  pytransitions      {1e6 * t_theirs / steps:8.2f} us/sample")
    print(f"  ratio              {t_theirs / t_ours:8.1f}x faster (bar: >= 10x)")


def bench_batch(n: int, length: int) -> None:
    sup = compile(load(SPEC))
    arrays = make_arrays(n, length, seed=2)
    sup.run_batch({k: v[:1, :1] for k, v in arrays.items()})  # build the tables once
    t_batch = best_of(lambda: sup.run_batch(arrays), 3)
    # The bare numpy table loop on the same arrays: encode a tile, one gather per tick (the
    # fallback where numba is not installed).
    runner = BatchRunner(sup.rule)
    t_numpy = best_of(lambda: runner.run(arrays, None, compiled=False), 3)
    # Baseline in the same run: a Python loop over step on a slice of the same traces.
    rows = max(1, n // 200)
    traces = [samples(arrays, r) for r in range(rows)]

    def loop() -> None:
        for trace in traces:
            state = sup.initial()
            for sample in trace:
                state, _ = sup.step(state, sample)

    t_loop = best_of(loop, 1)
    rate = n * length / t_batch
    loop_rate = rows * length / t_loop
    tracemalloc.start()
    result = sup.run_batch(arrays)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    extra = peak - result.nbytes
    inputs_mb = sum(a.nbytes for a in arrays.values()) / 1e6
    print(f"run_batch, {n} traces x {length} ticks")
    print(f"  load               {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(
        f"  run_batch          {rate / 1e6:8.1f} M sample-steps/s (bar: >= 50; "
        f"{'compiled' if analysis.COMPILED else 'numpy: numba not installed'})"
    )
    print(
        f"  bare numpy loop    {n * length / t_numpy / 1e6:8.1f} M sample-steps/s "
        f"(run_batch {t_numpy / t_batch:.1f}x; bar: >= 4x)"
    )
    print(f"  loop over step     {loop_rate / 1e6:8.3f} M sample-steps/s")
    print(f"  ratio              {rate / loop_rate:8.0f}x")
    print(
        f"  memory beyond inputs and result: {extra / 1e6:.1f} MB "
        f"= {extra / n:.0f} bytes per trace (inputs: {inputs_mb:.0f} MB)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    args = parser.parse_args()
    if args.quick:
        bench_step(20, 100)
        bench_batch(1000, 200)
    else:
        bench_step(200, 200)
        bench_batch(10_000, 1_000)


if __name__ == "__main__":
    main()
