"""Benchmarks of the compiled supervisor, with baselines measured in the same run.

    python bench/automaton_bench.py            # everything, printed as a table
    python bench/automaton_bench.py --quick    # smaller sizes (a smoke run)
    python bench/automaton_bench.py --only-step --baseline REV   # step, also of commit REV

1. ``Supervisor.step`` against the same automaton written with pytransitions (the
   ``transitions`` package), both validating each sample, counting the timers and computing
   outputs, over traces drawn apart from this file: the fuzz generator's (a seeded campaign's
   first batch), the same with defaulted fields left out, closed-loop episodes' and the
   shipped ones; the states they reach are checked equal on every sample. With
   ``--baseline REV``, ``step`` of this tree and of commit REV over the same traces, each in
   a fresh process.
2. ``Supervisor.run_batch`` on 10,000 traces x 1,000 ticks: sample-steps per second, the
   ratio to a Python loop over ``step``, and the peak memory it allocates beyond its inputs
   and result (tracemalloc sees numpy's buffers).
"""

from __future__ import annotations

import argparse
import math
import os
import pickle
import sys
import tempfile
import time
import tracemalloc
from fractions import Fraction
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from automaton import analysis, compile, load, read_trace  # noqa: E402
from automaton._batch import BatchRunner  # noqa: E402  (the numpy walk, for the baseline)
from bench.trees import child_words, extract, interleaved, load_text  # noqa: E402
from verify.fuzz import tracegen as tg  # noqa: E402
from verify.fuzz.product import Product  # noqa: E402
from verify.proxy.episodes import EXPERIMENT, Surgeon, run_episode  # noqa: E402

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

    One ``tick`` trigger carries the validated sample; ``prepare_event`` counts the two
    timers (band, and held: the confident readings of the action the state waits for),
    conditions are model methods named by string, ``finalize_event`` sets the outputs, and an
    invalid sample goes to ERR with both timers reset, as taskvet does. Validation follows the
    spec's trace rules (defaults, ``_`` annotations, ints as numbers, ``t`` increasing; a
    sample's ``t`` is accepted even when another field is bad). Thresholds are read from the
    spec, timer bounds as whole ticks.
    """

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
    WAITS_FOR: ClassVar[dict[str, str]] = {
        "I": "A04",
        "GTR": "A05",
        "G": "A06",
        "GTT": "A07",
        "R": "A08",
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
        ("I", "GTR", "held_long_enough"),
        ("GTR", "G", "held_at_goal"),
        ("G", "GTT", "held_long_enough"),
        ("GTT", "R", "held_at_goal"),
        ("R", "End", "held_long_enough"),
    ]
    FIELDS = frozenset(("t", "action", "alpha", "at_goal", "user"))

    def __init__(self, spec: Any) -> None:
        from transitions import Machine

        par = {p.name: Fraction(p.value) for p in spec.parameters.values()}
        period = Fraction(spec.period)
        self.T_l, self.T_h = float(par["T_l"]), float(par["T_h"])
        self.band_ticks = math.floor(par["M_tol"] / period)  # band > M_tol: more ticks than this
        self.held_ticks = math.ceil(par["T_conf"] / period)  # held >= T_conf: at least this
        self.band = self.held = 0
        self.last_t = -math.inf
        self.goal, self.gripper, self.speed = "none", "open", 0.0
        after = ["reset_band", "reset_held"]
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
            {"trigger": "tick", "source": "UI", "dest": dest, "conditions": cond, "after": after}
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
            {
                "trigger": "tick",
                "source": src,
                "dest": dest,
                "conditions": cond,
                "after": "reset_held",
            }
            for src, dest, cond in self.AUTONOMOUS
        ]
        rows.append({"trigger": "invalid", "source": "*", "dest": "ERR", "after": after})
        self.machine = Machine(
            model=self,
            states=list(self.OUTPUTS),
            transitions=rows,
            initial="I",
            auto_transitions=False,
            ignore_invalid_triggers=True,
            prepare_event="count_timers",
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
        return self.band > self.band_ticks

    def held_long_enough(self, sample: dict[str, Any]) -> bool:
        return self.held >= self.held_ticks

    def held_at_goal(self, sample: dict[str, Any]) -> bool:
        return self.held >= self.held_ticks and bool(sample["at_goal"])

    # callbacks
    def count_timers(self, sample: dict[str, Any] | None = None) -> None:
        if sample is not None:
            alpha = sample["alpha"]
            self.band = self.band + 1 if self.T_l < alpha < self.T_h else 0
            waits = self.WAITS_FOR.get(self.state)  # type: ignore[attr-defined]
            confident = alpha >= self.T_h and sample["action"] == waits
            self.held = self.held + 1 if confident else 0

    def reset_band(self, sample: dict[str, Any] | None = None) -> None:
        self.band = 0

    def reset_held(self, sample: dict[str, Any] | None = None) -> None:
        self.held = 0

    def update_outputs(self, sample: dict[str, Any] | None = None) -> None:
        goal, gripper, speed = self.OUTPUTS[self.state]  # type: ignore[attr-defined]
        self.goal = goal or self.goal
        self.gripper = gripper or self.gripper
        self.speed = sample["alpha"] if speed is None and sample is not None else speed or 0.0

    # validation
    def accepted_t(self, sample: dict[str, Any]) -> float | None:
        t = sample.get("t")
        if type(t) is int and -(2**1023) < t < 2**1023:
            t = float(t)
        if type(t) is float and math.isfinite(t) and t > self.last_t:
            return t
        return None

    def inputs(self, sample: dict[str, Any]) -> dict[str, Any] | None:
        """The sample's inputs, defaults filled in, or None when one is missing or bad."""
        alpha = sample.get("alpha")
        if type(alpha) is int and -(2**1023) < alpha < 2**1023:
            alpha = float(alpha)
        values = {
            "action": sample.get("action"),
            "alpha": alpha,
            "at_goal": sample.get("at_goal", False),
            "user": sample.get("user", "none"),
        }
        ok = (
            type(values["action"]) is str
            and values["action"] in ACTIONS
            and type(alpha) is float
            and 0.0 <= alpha <= 1.0
            and type(values["at_goal"]) is bool
            and type(values["user"]) is str
            and values["user"] in USERS
        )
        present = 3 + ("at_goal" in sample) + ("user" in sample)
        if ok and len(sample) != present:  # the other fields must be annotations
            ok = all(k in self.FIELDS or (type(k) is str and k[:1] == "_") for k in sample)
        return values if ok else None

    def step(self, sample: Any) -> str:
        values = None
        if type(sample) is dict:
            t = self.accepted_t(sample)
            if t is not None:
                self.last_t = t
                values = self.inputs(sample)
        if values is not None:
            self.tick(values)  # type: ignore[attr-defined]  # added by Machine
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


def fuzz_traces(spec: Any, n: int) -> list[list[Any]]:
    """The first ``n`` traces that ``taskvet fuzz --seed 3`` draws (its batch 0), with their
    invalid samples: every field written."""
    product = Product(spec)
    plan = tg.plan(spec, product.a)
    batch = tg.generate(spec, plan, n, 200, [3, 0])
    return [tg.samples(spec, plan, batch, row) for row in range(n)]


def without_defaults(spec: Any, traces: list[list[Any]]) -> list[list[Any]]:
    """The same traces with every field that equals its input's default left out, as a trace
    file may write them."""
    defaults = {i.name: i.default for i in spec.inputs.values() if i.default is not None}

    def lean(sample: Any) -> Any:
        if not isinstance(sample, dict):
            return sample
        return {
            k: v
            for k, v in sample.items()
            if not (k in defaults and type(v) is type(defaults[k]) and v == defaults[k])
        }

    return [[lean(s) for s in trace] for trace in traces]


def episode_traces(spec: Any, n: int) -> list[list[Any]]:
    """The traces of ``n`` closed-loop episodes (the input of ``taskvet replay``; the script's
    readings, the surgeon's console): ``at_goal`` left to its default, a ``_surgeon`` note on
    every sample."""
    return [
        list(run_episode(spec, Surgeon.draw(user=u, population=EXPERIMENT)).samples)
        for u in range(n)
    ]


def shipped_traces(copies: int) -> list[list[Any]]:
    """The shipped traces (``specs/traces/*.jsonl``), each ``copies`` times."""
    files = sorted((ROOT / "specs" / "traces").glob("*.jsonl"))
    return [list(read_trace(f)) for f in files] * copies


def trace_sets(spec: Any, quick: bool) -> dict[str, list[list[Any]]]:
    fuzzed = fuzz_traces(spec, 20 if quick else 200)
    return {
        "fuzz traces (taskvet fuzz --seed 3, batch 0; invalid samples included)": fuzzed,
        "the same, fields at their default left out": without_defaults(spec, fuzzed),
        # each episode 8 times, so that the set is timed over as many samples as the others
        "closed-loop episodes, 8 times each (taskvet replay's input; at_goal omitted, notes)": (
            episode_traces(spec, 2 if quick else 16) * 8
        ),
        "shipped traces (specs/traces; at_goal and user omitted)": (
            shipped_traces(10 if quick else 200)
        ),
    }


def taskvet_states(sup: Any, traces: list[list[Any]]) -> list[list[str]]:
    out = []
    for trace in traces:
        state = sup.initial()
        row = []
        for sample in trace:
            state, tick = sup.step(state, sample)
            row.append(tick.state)
        out.append(row)
    return out


def pytransitions_states(spec: Any, traces: list[list[Any]]) -> list[list[str]]:
    out = []
    for trace in traces:
        machine = PyTransitionsSupervisor(spec)
        out.append([machine.step(sample) for sample in trace])
    return out


def taskvet_loop(sup: Any, traces: list[list[Any]]) -> None:
    """What is timed: every trace from the initial state, the ticks dropped."""
    step = sup.step
    for trace in traces:
        state = sup.initial()
        for sample in trace:
            state, _ = step(state, sample)


def pytransitions_loop(spec: Any, traces: list[list[Any]]) -> None:
    for trace in traces:
        step = PyTransitionsSupervisor(spec).step
        for sample in trace:
            step(sample)


# Times step over pickled trace sets in a fresh process of a code tree (this one, or a
# baseline commit's): the before and after of a change, measured in the same run.
_CHILD = """
import pickle, sys, time
from automaton import compile, load
sup = compile(load(sys.argv[1]))
with open(sys.argv[2], "rb") as f:
    sets = pickle.load(f)
repeat = int(sys.argv[3])
step = sup.step
def run(traces):
    for trace in traces:
        state = sup.initial()
        for sample in trace:
            state, tick = step(state, sample)
for traces in sets:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        run(traces)
        best = min(best, time.process_time() - t0)
    print(best)
"""


def bench_step(quick: bool, baselines: list[str]) -> None:
    spec = load(SPEC)
    sup = compile(spec)
    sets = trace_sets(spec, quick)
    repeat = 3 if quick else 5
    print(f"step against pytransitions, {SPEC.name} (load {load_text()})")
    for name, traces in sets.items():
        ours, theirs = taskvet_states(sup, traces), pytransitions_states(spec, traces)
        steps = sum(len(t) for t in traces)
        agree = sum(
            a == b for x, y in zip(ours, theirs, strict=True) for a, b in zip(x, y, strict=True)
        )
        t_ours = best_of(lambda traces=traces: taskvet_loop(sup, traces), repeat)
        t_theirs = best_of(lambda traces=traces: pytransitions_loop(spec, traces), repeat)
        invalid = sum(tick.invalid is not None for trace in traces for tick in sup.run(trace))
        print(f"  {name}")
        print(
            f"    {len(traces)} traces, {steps} samples ({invalid} invalid); states agree on "
            f"{agree}/{steps}"
        )
        print(
            f"    taskvet {1e6 * t_ours / steps:6.2f} us/sample, pytransitions "
            f"{1e6 * t_theirs / steps:6.2f} us/sample: {t_theirs / t_ours:5.1f}x (bar: >= 10x)"
        )
        assert agree == steps, "the pytransitions model and step disagree"
    print(f"  load after: {load_text()}")
    if baselines:
        step_against_commits(sets, baselines, repeat)


def step_against_commits(
    sets: dict[str, list[list[Any]]], baselines: list[str], repeat: int
) -> None:
    """step of this tree and of each baseline commit, over the same traces, fresh processes."""
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "traces.pickle"
        data.write_bytes(pickle.dumps(list(sets.values())))
        runs: dict[str, tuple[Path, str]] = {"this tree": (ROOT, "")}
        for rev in baselines:
            into = Path(tmp) / rev
            into.mkdir()
            runs[f"commit {rev}"] = (extract(rev, into), "")

        def measure(tree: Path, _: str) -> tuple[float, str]:
            spec = tree / SPEC.relative_to(ROOT)
            words = child_words(tree, _CHILD, str(spec), str(data), str(repeat))
            return sum(float(w) for w in words), " ".join(words)

        print("step, this tree against commits, each in a fresh process (us/sample)")
        best = interleaved(runs, 3, measure)
    steps = [sum(len(t) for t in traces) for traces in sets.values()]
    mine = [float(w) for w in best["this tree"][1].split()]
    for label, (_, words) in best.items():
        times = [float(w) for w in words.split()]
        cells = ", ".join(
            f"{1e6 * t / n:.3f} ({t / m:.2f}x)" for t, n, m in zip(times, steps, mine, strict=True)
        )
        print(f"   {label:18s} {cells}")
    print("   (the sets in the order above; in brackets the time against this tree's)")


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
    parser.add_argument(
        "--baseline",
        action="append",
        default=[],
        metavar="REV",
        help="also time step of commit REV on the same traces (repeatable)",
    )
    parser.add_argument("--only-step", action="store_true", help="skip the run_batch section")
    args = parser.parse_args()
    bench_step(args.quick, args.baseline)
    if not args.only_step:
        bench_batch(1000, 200) if args.quick else bench_batch(10_000, 1_000)


if __name__ == "__main__":
    main()
