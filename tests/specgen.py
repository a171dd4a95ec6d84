"""Hypothesis strategies for random specs and the arrays of random traces over them."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import strategies as st

from automaton import Spec, loads

PARAMS = {"p": "0.25", "q": "0.6", "r": "2.0"}
ENUM = ["u", "v", "w"]

REAL_ATOMS = [
    "x <= p",
    "x < p",
    "x >= q",
    "x > 0.5",
    "x == p",
    "x != q",
    "p < x < q",
    "2 * x - 0.3 >= p",
    "x / 4 + p > 0.3",
    "-x < -p",
    "x in [p, 0.5]",
    "0.1 + x * 3 <= r",
    "y > p",
    "y <= 0",
]
OTHER_ATOMS = ["e == u", "e != v", "e in [u, w]", "flag", "not flag", "true", "false", "x < q"]
TIMER_ATOMS = ["{t} > r", "{t} >= 0.3", "{t} * 2 < 1", "{t} == 0.5", "r <= {t}"]


@st.composite
def guards(draw: st.DrawFn, timers: list[str], states: list[str], depth: int = 2) -> str:
    choices = REAL_ATOMS + OTHER_ATOMS + [f"state == {s}" for s in states]
    for t in timers:
        choices += [a.format(t=t) for a in TIMER_ATOMS]
    if depth == 0 or draw(st.integers(0, 2)) > 0:
        return draw(st.sampled_from(choices))
    op = draw(st.sampled_from(["and", "or", "not"]))
    if op == "not":
        return f"not ({draw(guards(timers, states, depth - 1))})"
    left = draw(guards(timers, states, depth - 1))
    right = draw(guards(timers, states, depth - 1))
    return f"({left}) {op} ({right})"


def _properties(draw: st.DrawFn, states: list[str], timers: list[str]) -> list[str]:
    """Property lines of every kind over the spec's atoms (a few hold, most fail)."""
    atoms = [
        *[f"state == {s}" for s in states],
        *[f"prev(state) == {s}" for s in states],
        "x <= p",
        "x > 0.5",
        "e == u",
        "flag",
        "out == 0",
        "mode == m1",
        "prev(mode) == m0",
        *[a.format(t=t) for t in timers for a in TIMER_ATOMS[:2]],
    ]
    atom = st.sampled_from(atoms)
    lines = ["properties:"]
    for k in range(draw(st.integers(1, 5))):
        kind = draw(
            st.sampled_from(["invariant", "reachable", "response", "precedence", "leads_to", "ltl"])
        )
        a, b = draw(atom), draw(atom)
        body = {
            "invariant": f'"{a} -> {b}"',
            "reachable": f'"{a} and {b}"',
            "response": f'{{if: "{a}", then: "{b}", within: {draw(st.integers(0, 3))} ticks}}',
            "precedence": f'{{before: "{a}", then: "{b}"}}',
            "leads_to": f'{{if: "{a}", then: "{b}"}}',
            "ltl": f'"G ({a} -> F {b})"',
        }[kind]
        lines.append(f"  - {{name: p{k}, {kind}: {body}}}")
    if draw(st.booleans()):
        lines.append("assumptions:")
        lines.append(f'  - {{name: fair, ltl: "G F {draw(atom)}"}}')
    return lines


@st.composite
def specs(draw: st.DrawFn, abstractable: bool = False, properties: bool = False) -> Spec:
    """A random valid spec over inputs x, y (real), e (enum), flag (bool).

    ``abstractable`` keeps the real output from being held where it is computed from inputs,
    which the exact abstraction cannot remember; ``properties`` adds a few properties of every
    kind (and sometimes a fairness assumption).
    """
    n_states = draw(st.integers(2, 5))
    states = [f"S{k}" for k in range(n_states)]
    n_timers = draw(st.integers(0, 2))
    timers = [f"tm{k}" for k in range(n_timers)]
    on_invalid = draw(st.sampled_from(states))
    x_lo, x_hi = draw(st.sampled_from([("0", "1"), ("-2", "3"), ("0.25", "0.6")]))
    lines = [
        "taskvet: 1",
        "name: random",
        f"period: {draw(st.sampled_from(['0.1', '0.05', '0.25', '1']))}",
        "parameters: {" + ", ".join(f"{k}: {v}" for k, v in PARAMS.items()) + "}",
        "inputs:",
        f"  x: {{type: real, min: {x_lo}, max: {x_hi}}}",
        "  y: {type: real, min: -1, max: 1, default: 0.5}",
        f"  e: {{type: enum, values: [{', '.join(ENUM)}]}}",
        "  flag: {type: bool, default: false}",
        "timers:" + ("" if timers else " {}"),
    ]
    for t in timers:
        while_ = draw(st.one_of(st.just("true"), guards([], states, 1)))
        lines.append(f'  {t}: {{while: "{while_}"}}')
    lines.append("outputs:")
    lines.append("  out: {type: real, min: -10, max: 10}")
    lines.append("  mode: {type: enum, values: [m0, m1]}")
    lines.append("states:")
    for k, s in enumerate(states):
        fixed = k == 0 or s == on_invalid
        choices = ["0", "x", "2 * x - p"] if abstractable else ["0", "x", "hold", "2 * x - p"]
        out = draw(st.sampled_from(["0", "1.5"] if fixed else choices))
        mode = draw(st.sampled_from(["m0", "m1"] if fixed else ["m0", "m1", "hold"]))
        if k != 0 and s == on_invalid:
            mode = draw(st.sampled_from(["m0", "hold"]))
            out = draw(st.sampled_from(["0"] if abstractable else ["0", "hold"]))
        flags = "initial: true, " if k == 0 else ""
        lines.append(f'  {s}: {{{flags}outputs: {{out: "{out}", mode: {mode}}}}}')
    lines.append(f"on_invalid: {on_invalid}")
    lines.append("transitions:")
    for _ in range(draw(st.integers(1, 10))):
        kind = draw(st.sampled_from(["one", "list", "any"]))
        if kind == "one":
            src = draw(st.sampled_from(states))
        elif kind == "list":
            src = (
                "["
                + ", ".join(
                    draw(st.lists(st.sampled_from(states), min_size=1, max_size=3, unique=True))
                )
                + "]"
            )
        else:
            excluded = draw(st.lists(st.sampled_from(states), max_size=2, unique=True))
            src = "any" + (f", except: [{', '.join(excluded)}]" if excluded else "")
        to = draw(st.sampled_from(states))
        when = draw(guards(timers, states))
        if timers and draw(st.booleans()):  # make timers matter often
            atom = draw(st.sampled_from(TIMER_ATOMS)).format(t=draw(st.sampled_from(timers)))
            when = draw(st.sampled_from([atom, f"({atom}) and ({when})", f"({atom}) or ({when})"]))
        reset = draw(st.lists(st.sampled_from(timers), unique=True)) if timers else []
        reset_text = f", reset: [{', '.join(reset)}]" if reset else ""
        lines.append(f'  - {{from: {src}, to: {to}, when: "{when}"{reset_text}}}')
    if properties:
        lines += _properties(draw, states, timers)
    return loads("\n".join(lines) + "\n", "random.yaml")


def _boundaries(spec: Spec) -> list[float]:
    values = [0.0, 0.5, 0.1, -0.1, 1 / 3]
    for p in spec.parameters.values():
        values.append(p.float_value)
    d = spec.inputs["x"].domain
    values += [d.min, d.max]  # type: ignore[union-attr]
    around = []
    for v in values:
        around += [v, math.nextafter(v, -math.inf), math.nextafter(v, math.inf)]
    # Where affine atoms flip: 2x - 0.3 = p, x/4 + p = 0.3, 0.1 + 3x = r.
    for flip in [(0.25 + 0.3) / 2, (0.3 - 0.25) * 4, (2.0 - 0.1) / 3]:
        around += [flip, math.nextafter(flip, -1), math.nextafter(flip, 2)]
    return around


@st.composite
def batches(draw: st.DrawFn, spec: Spec) -> dict[str, Any]:
    """Arrays (n_traces, T) for run_batch, with boundary values, runs and invalid samples.

    Hypothesis draws the shape and the mix; a seeded generator fills the values, so the mix
    (not hypothesis's preference for small values) decides how often samples are invalid.
    """
    n = draw(st.integers(1, 4))
    length = draw(st.integers(1, 80))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    p_invalid = draw(st.sampled_from([0.0, 0.01, 0.05, 0.2]))
    p_repeat = draw(st.sampled_from([0.0, 0.5, 0.8, 0.95]))
    d = spec.inputs["x"].domain
    lo, hi = d.min, d.max  # type: ignore[union-attr]
    special = np.array(_boundaries(spec))
    shape = (n, length)
    x = np.where(rng.random(shape) < 0.5, rng.choice(special, shape), rng.uniform(lo, hi, shape))
    bad = np.array([np.nan, np.inf, -np.inf, hi + 1, lo - 0.5])
    x = np.where(rng.random(shape) < p_invalid, rng.choice(bad, shape), x)
    y = np.where(
        rng.random(shape) < 0.5,
        rng.choice([0.25, 0.2500000000000001, 0.0], shape),
        rng.uniform(-1, 1, shape),
    )
    e = np.where(
        rng.random(shape) < p_invalid, rng.choice([-1, 3], shape), rng.integers(0, 3, shape)
    )
    flag = rng.random(shape) < 0.5
    # Runs: a tick repeats the previous one, so timers reach their thresholds.
    repeat = rng.random(shape) < p_repeat
    for j in range(1, length):
        for arr in (x, y, e, flag):
            arr[:, j] = np.where(repeat[:, j], arr[:, j - 1], arr[:, j])
    arrays: dict[str, Any] = {"x": x, "e": e.astype(np.int64), "flag": flag}
    if draw(st.booleans()):
        arrays["y"] = y
    if draw(st.booleans()):
        arrays["valid"] = rng.random(shape) >= p_invalid
    return arrays


def samples_of(spec: Spec, arrays: dict[str, Any], row: int) -> list[Any]:
    """The samples ``step`` sees for one row of ``arrays`` (the same values, as JSON would)."""
    from automaton import BadLine

    n_ticks = arrays["x"].shape[1]
    period = float(spec.period)
    out: list[Any] = []
    for j in range(n_ticks):
        if "valid" in arrays and not arrays["valid"][row, j]:
            out.append(BadLine("marked invalid"))
            continue
        sample: dict[str, Any] = {"t": period * (j + 1)}
        for name, inp in spec.inputs.items():
            if name not in arrays:
                continue
            value = arrays[name][row, j]
            values = getattr(inp.domain, "values", None)
            if values is not None:
                sample[name] = values[value] if 0 <= value < len(values) else f"bad{value}"
            elif value.dtype == bool:
                sample[name] = bool(value)
            else:
                sample[name] = float(value)
        out.append(sample)
    return out
