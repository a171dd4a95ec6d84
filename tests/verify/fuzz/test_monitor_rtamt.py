"""The runtime monitors agree with RTAMT, tick by tick, on the STL-expressible properties.

Each property of the bundled spec is translated into RTAMT's discrete-time STL: invariants and
past-time LTL as their body (evaluated on every tick), precedence with ``once`` and ``prev``,
bounded response as ``(p) implies (eventually[0:N] (q))``. Every comparison becomes a numeric
signal whose robustness is never zero, so its sign is always a verdict:

* a real input or output against a constant (or another real): the distance in doubles
  (``ordinal(x) - ordinal(c)``, exact for IEEE doubles) against a half-integer threshold, so
  ``alpha <= T_l`` is ``d < 0.5`` and ``alpha == T_l`` exactly is the point ``d == 0``;
* a timer against a duration: its tick count against the half-integer cut;
* the state, ``prev(state)``, enum and bool values: 0/1 indicator signals.

On an invalid tick a comparison that reads an input is false, and an invariant that reads an
input is not required (the semantics of ``taskvet check``); ``prev`` and ``Y`` are false on the
first tick. For a response, the monitor's verdict at tick ``k`` is RTAMT's verdict on the
trigger at ``k - within`` (the tick where its deadline passes); triggers whose window runs past
the end of the trace are pending, not violated, so they are not compared.
"""

from __future__ import annotations

import math
import struct
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

from hypothesis import example, given, settings
from hypothesis import strategies as st

from automaton import BadLine, Spec, Tick, compile, load, loads
from automaton import expr as ex
from automaton._evaluate import Codegen, timer_threshold
from automaton.model import BoolDomain, RealDomain
from tests.paths import SPEC
from verify.fuzz.monitor import Monitor, monitors
from verify.fuzz.strategies import Sample, task_traces, traces
from verify.logic.ltl import Atom, Formula, Unary
from verify.logic.properties import Property, parse_properties

with warnings.catch_warnings():  # its ANTLR runtime imports the deprecated typing.io
    warnings.simplefilter("ignore", DeprecationWarning)
    import rtamt  # the dev extra installs it: missing, it is a failure, never a skip

BUNDLED = load(SPEC)
SUP = compile(BUNDLED)
BIG = 1e30  # a distance far past any threshold: the value of a comparison made false


def ordinal(x: float) -> int:
    """The position of a double among all doubles (monotone; -0.0 and 0.0 share 0)."""
    i: int = struct.unpack("<q", struct.pack("<d", float(x)))[0]
    return i if i >= 0 else -(i & 0x7FFFFFFFFFFFFFFF)


class NotExpressible(Exception):
    pass


@dataclass
class Row:
    """What the signals of one tick are computed from."""

    tick: Tick
    inputs: dict[str, Any]  # {} on an invalid tick
    invalid: bool
    first: bool
    prev_state: str
    prev_outputs: dict[str, Any]
    prev_timers: tuple[int, ...]


Signal = Callable[[Row], float]


@dataclass
class Encoder:
    """Property expressions -> RTAMT STL text over numeric signals."""

    spec: Spec
    signals: dict[str, Signal] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.gen = Codegen(self.spec)
        self.timer_index = {n: k for k, n in enumerate(self.spec.timers)}
        self.signals["nf"] = lambda r: 0.0 if r.first else 1.0
        self.signals["one"] = lambda r: 1.0
        self.signals["inv"] = lambda r: 1.0 if r.invalid else 0.0

    def signal(self, fn: Signal) -> str:
        name = f"p{len(self.signals)}"
        self.signals[name] = fn
        return name

    # ------------------------------------------------------------------ expressions

    def expr(self, node: ex.Expr) -> str:
        match node:
            case ex.Literal_(value=v):
                return "(one > 0.5)" if v else "(one < 0.5)"
            case ex.Not(operand=a):
                return f"(not {self.expr(a)})"
            case ex.BoolOp(op=op, operands=ops):
                return "(" + f" {op} ".join(self.expr(a) for a in ops) + ")"
            case ex.Implies(left=a, right=b):
                return f"({self.expr(a)} implies {self.expr(b)})"
            case ex.In(item=item, options=options):
                return "(" + " or ".join(self.compare(item, "==", o) for o in options) + ")"
            case ex.Compare(operands=ops, ops=cmps):
                pairs = [self.compare(ops[k], op, ops[k + 1]) for k, op in enumerate(cmps)]
                return "(" + " and ".join(pairs) + ")"
            case ex.Name(id=ident) if ident in self.spec.inputs:
                if not isinstance(self.spec.inputs[ident].domain, BoolDomain):
                    raise NotExpressible(ident)
                name = self.signal(lambda r, n=ident: 1.0 if r.inputs.get(n) is True else 0.0)
                return f"({name} > 0.5)"
        raise NotExpressible(ex.unparse(node))

    def term(self, node: ex.Expr) -> tuple[str, Any]:
        """What one side of a comparison is: a kind and what to read."""
        spec = self.spec
        if isinstance(node, ex.Name):
            ident = node.id
            if ident in spec.inputs:
                d = spec.inputs[ident].domain
                kind = "real" if isinstance(d, RealDomain) else "enum"
                if isinstance(d, BoolDomain):
                    kind = "bool"
                return kind, ("input", ident)
            if ident in spec.outputs:
                d = spec.outputs[ident].domain
                return ("real" if isinstance(d, RealDomain) else "enum"), ("output", ident)
            if ident in spec.timers:
                return "timer", ("timer", ident)
            if ident == "state":
                return "enum", ("state", None)
        if isinstance(node, ex.Call) and node.func == "prev":
            (arg,) = node.args
            assert isinstance(arg, ex.Name)
            if arg.id == "state":
                return "enum", ("prev_state", None)
            if arg.id in spec.timers:
                return "timer", ("prev_timer", arg.id)
            d = spec.outputs[arg.id].domain
            return ("real" if isinstance(d, RealDomain) else "enum"), ("prev_output", arg.id)
        frag = self.gen.operand(node)
        if frag.is_const and frag.kind == "sym":
            return "sym", frag.const
        if frag.is_const and frag.kind in ("exact", "float"):
            return "const", frag.const
        raise NotExpressible(ex.unparse(node))

    @staticmethod
    def read(where: tuple[str, Any], r: Row) -> Any:
        kind, name = where
        if kind == "input":
            return r.inputs[name]
        if kind == "output":
            return r.tick.outputs[name]
        if kind == "state":
            return r.tick.state
        if kind == "prev_state":
            return r.prev_state
        if kind == "prev_output":
            return r.prev_outputs[name]
        raise AssertionError(kind)

    def compare(self, a: ex.Expr, op: str, b: ex.Expr) -> str:
        (ka, wa), (kb, wb) = self.term(a), self.term(b)
        flip = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "==", "!=": "!="}
        if ka in ("const", "sym") and kb not in ("const", "sym"):
            (ka, wa), (kb, wb), op = (kb, wb), (ka, wa), flip[op]
        reads_input = any(
            k in ("real", "enum", "bool") and w[0] == "input" for k, w in ((ka, wa), (kb, wb))
        )
        if ka == "enum" and kb == "sym" and op in ("==", "!="):
            want = wb

            def indicator(r: Row, w: Any = wa, v: Any = want) -> float:
                if reads_input and r.invalid:
                    return 0.0
                return 1.0 if (self.read(w, r) == v) == (op == "==") else 0.0

            return f"({self.signal(indicator)} > 0.5)"
        if ka == "enum" and kb == "enum" and op in ("==", "!="):

            def same(r: Row, x: Any = wa, y: Any = wb) -> float:
                if reads_input and r.invalid:
                    return 0.0
                return 1.0 if (self.read(x, r) == self.read(y, r)) == (op == "==") else 0.0

            return f"({self.signal(same)} > 0.5)"
        if ka == "timer" and kb == "const":
            got = timer_threshold(op, Fraction(wb), self.spec.period)
            if isinstance(got, bool):
                return "(one > 0.5)" if got else "(one < 0.5)"
            op2, n = got
            k = self.timer_index[wa[1]]
            prev = wa[0] == "prev_timer"

            def count(r: Row, k: int = k, n: int = n, prev: bool = prev) -> float:
                c = r.prev_timers[k] if prev else r.tick.timer_counts[k]
                return float(c - n)

            return self.threshold(self.signal(count), op2, False)
        if ka == "real" and kb in ("real", "const"):

            def distance(r: Row, x: Any = wa, y: Any = wb, other: str = kb) -> float:
                left = float(self.read(x, r))
                right = float(y) if other == "const" else float(self.read(y, r))
                d = float(ordinal(left) - ordinal(right))
                return abs(d) if op in ("==", "!=") else d

            return self.threshold(self.signal(distance), op, reads_input)
        raise NotExpressible(f"{ex.unparse(a)} {op} {ex.unparse(b)}")

    def threshold(self, name: str, op: str, reads_input: bool) -> str:
        """``d OP 0`` for an integer-valued d, as a comparison with a half-integer."""
        text = {
            "<": f"({name} < -0.5)",
            "<=": f"({name} < 0.5)",
            ">": f"({name} > 0.5)",
            ">=": f"({name} > -0.5)",
            "==": f"({name} < 0.5)",
            "!=": f"({name} > 0.5)",
        }[op]
        if reads_input:  # false on an invalid tick: move the value far to the false side
            fn = self.signals[name]
            false = {"<": BIG, "<=": BIG, "==": BIG, ">": -BIG, ">=": -BIG, "!=": 0.0}[op]
            self.signals[name] = lambda r, f=fn, v=false: v if r.invalid else f(r)
        return text

    # ------------------------------------------------------------------ temporal

    def ltl(self, f: Formula) -> str:
        if isinstance(f, Atom):
            if f.expr is None:
                return "(one > 0.5)" if f.text == "true" else "(one < 0.5)"
            return self.expr(f.expr)
        if isinstance(f, Unary):
            arg = self.ltl(f.arg)
            if f.op == "not":
                return f"(not {arg})"
            if f.op == "Y":
                return f"((nf > 0.5) and prev({arg}))"
            if f.op == "O":
                return f"(once {arg})"
            if f.op == "H":
                return f"(historically {arg})"
            raise NotExpressible(f.op)
        left, right = self.ltl(f.left), self.ltl(f.right)
        if f.op in ("and", "or"):
            return f"({left} {f.op} {right})"
        if f.op == "->":
            return f"({left} implies {right})"
        if f.op == "S":
            return f"({left} since {right})"
        raise NotExpressible(f.op)


@dataclass
class Translated:
    prop: Property
    stl: Any  # the parsed RTAMT specification
    signals: dict[str, Signal]
    lag: int  # ticks from RTAMT's verdict to the monitor's (a response's deadline)


def translate(spec: Spec, prop: Property) -> Translated | None:
    enc = Encoder(spec)
    try:
        if prop.kind == "invariant":
            body = prop.parts[""]
            text = enc.expr(body)
            if ex.names(body) & set(spec.inputs):
                text = f"((inv > 0.5) or {text})"
            lag = 0
        elif prop.kind == "response":
            p, q = enc.expr(prop.parts["if"]), enc.expr(prop.parts["then"])
            lag = prop.within or 0
            text = f"({p} implies (eventually[0:{lag}] {q}))"
        elif prop.kind == "precedence":
            before, then = enc.expr(prop.parts["before"]), enc.expr(prop.parts["then"])
            text = f"((not {then}) or ((nf > 0.5) and prev(once {before})))"
            lag = 0
        elif prop.kind == "ltl" and isinstance(prop.formula, Unary) and prop.formula.op == "G":
            text = enc.ltl(prop.formula.arg)
            lag = 0
        else:
            return None
    except NotExpressible:
        return None
    stl = rtamt.StlDiscreteTimeSpecification()
    for name in enc.signals:
        stl.declare_var(name, "float")
    stl.spec = text
    stl.parse()
    return Translated(prop, stl, enc.signals, lag)


TRANSLATED = [t for p in parse_properties(BUNDLED) if (t := translate(BUNDLED, p)) is not None]
MONITORS: dict[str, Monitor] = {m.name: m for m in monitors(BUNDLED)}


def rows(spec: Spec, samples: Sequence[Sample], ticks: Sequence[Tick]) -> list[Row]:
    sup_initial = SUP.initial()  # every spec here shares the bundled spec's initial state
    prev_state = spec.initial_state
    prev_outputs = dict(zip(SUP.output_names, sup_initial.outputs, strict=True))
    prev_timers = sup_initial.counts
    defaults = {n: i.default for n, i in spec.inputs.items() if i.default is not None}
    out = []
    for k, (sample, tick) in enumerate(zip(samples, ticks, strict=True)):
        invalid = tick.invalid is not None
        inputs = {} if invalid or isinstance(sample, BadLine) else {**defaults, **sample}
        out.append(Row(tick, inputs, invalid, k == 0, prev_state, prev_outputs, prev_timers))
        prev_state, prev_outputs, prev_timers = tick.state, tick.outputs, tick.timer_counts
    return out


def robustness(t: Translated, data: list[Row]) -> list[float]:
    # One extra sample at the end (RTAMT 0.4 cannot evaluate a one-sample trace); no verdict
    # compared reads it: past operators look back, and response windows that reach it are
    # pending, not compared.
    padded = [*data, data[-1]]
    dataset: dict[str, list[float]] = {"time": [float(k) for k in range(len(padded))]}
    for name, fn in t.signals.items():
        dataset[name] = [fn(r) for r in padded]
    return [float(v) for _, v in t.stl.evaluate(dataset)][: len(data)]


def check_agreement(samples: list[Sample]) -> None:
    if not samples:
        return
    ticks = SUP.run(samples)
    data = rows(BUNDLED, samples, ticks)
    for t in TRANSLATED:
        rob = robustness(t, data)
        assert all(v != 0 and not math.isnan(v) for v in rob), (t.prop.name, rob)
        m = MONITORS[t.prop.name]
        m.reset()
        verdicts = [m.step(tick, sample) for tick, sample in zip(ticks, samples, strict=True)]
        for k, ok in enumerate(verdicts):
            expected = True if k < t.lag else rob[k - t.lag] > 0
            assert ok == expected, (t.prop.name, k, samples[: k + 1], rob[: k + 1])


def test_the_stl_subset_covers_the_bundled_suite() -> None:
    covered = {t.prop.name for t in TRANSLATED}
    monitorable = set(MONITORS)
    # Every monitorable property of the bundled spec is expressible (the others are
    # reachability and leads_to, which have no finite-trace verdict).
    assert covered == monitorable, monitorable - covered
    kinds = {t.prop.kind for t in TRANSLATED}
    assert kinds == {"invariant", "response", "precedence", "ltl"}


@given(task_traces(BUNDLED, max_ticks=80))
@settings(max_examples=120)
def test_monitors_agree_with_rtamt_on_task_traces(samples: list[Sample]) -> None:
    check_agreement(samples)


@given(traces(BUNDLED, max_ticks=40, invalid=True))
@settings(max_examples=120)
def test_monitors_agree_with_rtamt_on_generic_traces(samples: list[Sample]) -> None:
    check_agreement(samples)


@given(
    st.lists(
        st.sampled_from([0.0, 0.125, math.nextafter(0.125, 1), 0.5, 0.6, 1.0]),
        min_size=1,
        max_size=30,
    ),
    st.lists(st.sampled_from(["none", "ack", "A01", "A04"]), min_size=30, max_size=30),
)
@settings(max_examples=80)
def test_monitors_agree_with_rtamt_at_the_thresholds(alphas: list[float], users: list[str]) -> None:
    samples: list[Sample] = [
        {"t": (k + 1) / 10, "action": "A04", "alpha": a, "at_goal": True, "user": users[k]}
        for k, a in enumerate(alphas)
    ]
    check_agreement(samples)


def test_a_violation_is_seen_by_both_on_the_same_tick() -> None:
    """The margin test's positive control: a broken supervisor violates in both views."""
    text = SPEC.read_text().replace("when: alpha <= T_l\n", "when: alpha < T_l\n", 1)
    from automaton import loads

    broken = loads(text, "broken.yaml")
    sup = compile(broken)
    (prop,) = [p for p in parse_properties(broken) if p.name == "low_confidence_stops"]
    t = translate(broken, prop)
    assert t is not None
    samples: list[Sample] = [
        {"t": 0.1, "action": "A01", "alpha": 0.9},
        {"t": 0.2, "action": "A01", "alpha": 0.125},  # == T_l: no longer ERR
    ]
    ticks = sup.run(samples)
    (m,) = monitors(broken, ["low_confidence_stops"])
    verdicts = [m.step(tick, s) for tick, s in zip(ticks, samples, strict=True)]
    rob = robustness(t, rows(broken, samples, ticks))
    assert verdicts == [True, False]
    assert rob[0] > 0 > rob[1]


def _drawn_traces(n: int) -> list[list[Sample]]:
    seen: list[list[Sample]] = []

    @given(task_traces(BUNDLED, max_ticks=80))
    @settings(max_examples=n, database=None)
    def collect(samples: list[Sample]) -> None:
        seen.append(samples)

    collect()
    return [s for s in seen if s]


def test_monitors_agree_with_rtamt_on_mutants_where_properties_fail() -> None:
    """On the spec's mutants the properties do fail: both views see the same violations."""
    from verify.check.mutation import mutants

    drawn = _drawn_traces(60)
    violated: dict[str, int] = {}
    for i, mutant in enumerate(mutants(BUNDLED)):
        if i % 3:
            continue
        sup = compile(mutant.spec)
        ms = {m.name: m for m in monitors(mutant.spec)}
        for samples in (drawn[i % len(drawn)], drawn[(i * 7 + 3) % len(drawn)]):
            ticks = sup.run(samples)
            data = rows(mutant.spec, samples, ticks)
            for t in TRANSLATED:
                rob = robustness(t, data)
                m = ms[t.prop.name]
                m.reset()
                for k, (tick, s) in enumerate(zip(ticks, samples, strict=True)):
                    ok = m.step(tick, s)
                    expected = True if k < t.lag else rob[k - t.lag] > 0
                    assert ok == expected, (mutant.name, t.prop.name, k, samples[: k + 1])
                    # The margin's sign is the verdict (-0.0: violated at distance 0).
                    assert (math.copysign(1.0, m.margin) > 0) == ok, (mutant.name, m.name, k)
                    violated[t.prop.name] = violated.get(t.prop.name, 0) + (not ok)
    seen = {name for name, n in violated.items() if n}
    assert len(seen) >= 10, violated


EXTRA_PROPERTIES = """\
  - name: ui_is_left_soon
    response: {if: state == UI, then: state != UI, within: 1 tick}
  - name: low_confidence_is_acknowledged
    response: {if: alpha <= T_l, then: user == ack or state == UI, within: "0.3 s"}
  - name: grasp_only_after_the_target
    precedence: {before: state == GTT, then: state == G}
  - name: ui_explained_by_the_past
    ltl: G (state == UI -> O (user == ack))
  - name: confident_history_keeps_err_away
    ltl: G (H alpha > T_l -> state in [I, GTR])
  - name: err_since_low_confidence
    ltl: G (state == ERR -> (state == ERR S (alpha <= T_l or not Y true)))
"""
EXTRA = loads(
    SPEC.read_text().replace("\nassumptions:\n", "\n" + EXTRA_PROPERTIES + "assumptions:\n", 1),
    "extra.yaml",
)
EXTRA_SUP = compile(EXTRA)
EXTRA_NAMES = {line.split(": ")[1] for line in EXTRA_PROPERTIES.splitlines() if "name:" in line}
EXTRA_TRANSLATED = [
    t
    for p in parse_properties(EXTRA)
    if p.name in EXTRA_NAMES and (t := translate(EXTRA, p)) is not None
]
EXTRA_COUNTS: dict[str, list[int]] = {}


# Uncertain for 2.2 s from the start: UI by the timeout, with no acknowledgement ever.
HOVER = [{"t": round(0.1 * (k + 1), 9), "action": "A01", "alpha": 0.3} for k in range(22)]


@given(task_traces(EXTRA, max_ticks=80))
@example(samples=HOVER)
@settings(max_examples=150)
def test_windows_and_past_operators_agree_with_rtamt(samples: list[Sample]) -> None:
    """Responses with a window, precedence and O / H / S / Y: both verdicts, tick by tick."""
    assert {t.prop.name for t in EXTRA_TRANSLATED} == EXTRA_NAMES
    ticks = EXTRA_SUP.run(samples)
    data = rows(EXTRA, samples, ticks)
    ms = {m.name: m for m in monitors(EXTRA, EXTRA_NAMES)}
    for t in EXTRA_TRANSLATED:
        rob = robustness(t, data)
        assert all(v != 0 for v in rob)
        m = ms[t.prop.name]
        verdicts = [m.step(tick, s) for tick, s in zip(ticks, samples, strict=True)]
        for k, ok in enumerate(verdicts):
            expected = True if k < t.lag else rob[k - t.lag] > 0
            assert ok == expected, (t.prop.name, k, samples[: k + 1], rob[: k + 1])
        counts = EXTRA_COUNTS.setdefault(t.prop.name, [0, 0])
        counts[0] += verdicts.count(True)
        counts[1] += verdicts.count(False)


def test_the_extra_properties_were_seen_both_ways() -> None:
    """Run after the test above (same module, in order): each property held and failed."""
    if not EXTRA_COUNTS:
        test_windows_and_past_operators_agree_with_rtamt()
    for name in EXTRA_NAMES:
        held, failed = EXTRA_COUNTS[name]
        assert held > 0 and failed > 0, (name, held, failed)


def test_the_margin_of_a_real_comparison_is_rtamts_robustness() -> None:
    """``speed <= alpha`` over the raw signals: RTAMT's robustness is alpha - speed, and the
    monitor's margin must be that number (its magnitude and, where not 0, its sign)."""
    stl = rtamt.StlDiscreteTimeSpecification()
    stl.declare_var("speed", "float")
    stl.declare_var("alpha", "float")
    stl.spec = "speed <= alpha"
    stl.parse()
    (m,) = monitors(BUNDLED, ["speed_within_confidence"])
    compared = 0
    for samples in _drawn_traces(30):
        ticks = SUP.run(samples)
        valid = [(tick, s) for tick, s in zip(ticks, samples, strict=True) if tick.invalid is None]
        if not valid:
            continue
        m.reset()
        margins = []
        for tick, s in zip(ticks, samples, strict=True):
            m.step(tick, s)
            if tick.invalid is None:
                margins.append(m.margin)
        series = [(float(t.outputs["speed"]), float(s["alpha"])) for t, s in valid]  # type: ignore[index]
        series.append(series[-1])  # RTAMT 0.4 cannot evaluate one sample
        rob = stl.evaluate(
            {
                "time": [float(k) for k in range(len(series))],
                "speed": [a for a, _ in series],
                "alpha": [b for _, b in series],
            }
        )
        for margin, (_, r) in zip(margins, rob, strict=False):
            assert abs(margin) == abs(r)
            assert r == 0 or (margin > 0) == (r > 0)
            compared += 1
    assert compared > 500
