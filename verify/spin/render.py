"""Writing the Promela model: declarations, one monitor and claim per property, the tick as
one ``d_step`` (several, for a long rule), and the ``ltl`` blocks; one method per section of
the file."""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from automaton import Spec, UnsupportedSpecError
from automaton import expr as ex
from automaton.analysis import InputPartition
from automaton.model import Hold
from verify.logic.ltl import Atom
from verify.logic.properties import Assumption, Property, assumptions_of, parse_properties
from verify.spin.model import PromelaModel, block_names, output_node
from verify.spin.syntax import (
    FALSE,
    conj,
    disj,
    ident,
    index_in,
    int_type,
    mentions,
    negate,
    show,
    spin_formula,
)

__all__ = ["TICK_MARK", "PromelaWriter", "to_promela"]

TICK_MARK = "@tick"
"""What the model prints once per tick (``spin -t`` replays count them)."""

RULE_CHUNK = 150
"""Transitions per ``d_step`` of a long rule: ``spin -a`` refuses a ``d_step`` of about 450."""


PrevVar = tuple[str, str, str]  # (Promela variable, the variable it copies, its type)

_CLAIM = re.compile(r"ltl (\S+) \{ (.*) \}")


class PromelaWriter:
    """The text of one :class:`PromelaModel`.

    The declarations, the tick's property monitors and the ``ltl`` claims are collected while
    the properties are written; the tick's body then decides which prev values and choices
    it must keep (what no claim reads is reset, so ticks that differ only there merge).
    """

    def __init__(self, model: PromelaModel) -> None:
        self.m = model
        self.spec: Spec = model.spec
        self.names = block_names(model.properties, model.assumptions, model.with_assumptions)
        self.n_states = len(model.state_names)
        self.initial = model.state_names.index(self.spec.initial_state)
        self.declarations: list[str] = []
        self.monitors: list[str] = []
        self.claims: list[str] = []
        self.atom_bit: dict[str, str] = {}

    def text(self) -> str:
        lines = self.header()
        self.variables()
        self.atoms()
        for prop in self.m.properties:
            self.property_section(prop)
        claims, monitors = "\n".join(self.claims), "\n".join(self.monitors)
        used_prev = self.used_prev(claims, monitors)
        self.prev_declarations(used_prev)
        lines += self.declarations
        lines += self.process(self.tick_steps(used_prev, claims))
        lines += self.trailer()
        return "\n".join(lines) + "\n"

    # ------------------------------------------------------------------ declarations

    def header(self) -> list[str]:
        spec = self.spec
        return [
            f"/* taskvet Promela export of {spec.name} ({Path(spec.file).name}) */",
            f"/* sha256 {spec.sha256} */",
            "/* One loop iteration is one tick; properties are read where ticked == 1. */",
            "",
            "/* states: " + ", ".join(f"{k} {n}" for k, n in enumerate(self.m.state_names)),
            "*/",
        ]

    def variables(self) -> None:
        m, out = self.m, self.declarations
        out.append(
            f"{int_type(self.n_states - 1)} st = {self.initial};  /* the state after the tick */"
        )
        for p in m.inputs:
            out.append(f"/* input {p.name}: {_describe_regions(p)} */")
        for p in m.inputs:
            out.append(
                f"{int_type(p.size - 1)} r_{ident(p.name)} = 0;  "
                f"/* the tick's region of {p.name} */"
            )
        for p in m.inputs:
            if p.size > 1:
                out.append(
                    f"{int_type(p.size - 1)} n_{ident(p.name)} = 0;  /* the next tick's choice */"
                )
        out.append("bit inv = 0;  /* the tick's sample was invalid */")
        out.append("bit n_inv = 0;")
        out.append("bit ticked = 0;  /* at least one tick has run */")
        out.append("bit taken = 0;  /* scratch: a transition was taken this tick */")
        if self.long_rule:
            out.append(
                f"{int_type(self.n_states - 1)} nst = 0;  /* scratch: the state being chosen */"
            )
        for t in m.timers:
            cuts = ", ".join(map(str, t.cuts)) or "none"
            out.append(
                f"{int_type(t.saturation)} c_{ident(t.name)} = 0;  "
                f"/* ticks, saturated at {t.saturation} (cuts {cuts}) */"
            )
            if self.long_rule:
                out.append(f"{int_type(t.saturation)} nc_{ident(t.name)} = 0;  /* scratch */")
        for k in m.memory:
            name = m.out_names[k]
            values = ", ".join(f"{j} {show(v)}" for j, v in enumerate(m.mem_values[k]))
            init = m.mem_index(k, m.initial_outputs[k])
            out.append(
                f"{int_type(len(m.mem_values[k]) - 1)} o_{ident(name)} = {init};  "
                f"/* output {name}: {values} */"
            )

    def atoms(self) -> None:
        for k, (text, e) in enumerate(self.m.atoms.items()):
            self.atom_bit[text] = f"a{k}"
            self.declarations.append(f"bit a{k} = 0;  /* LTL atom {text} on the tick */")
            self.monitors.append(f"if :: ({self.m.part(e)}) -> a{k} = 1 :: else -> a{k} = 0 fi;")

    # ------------------------------------------------------------------ properties

    def property_section(self, prop: Property) -> None:
        block = self.names[prop.name]
        written = len(self.claims)
        self.property_claims(prop, block)
        given = assumptions_of(prop, self.m.assumptions)
        if given:
            self.under_assumptions(given, block, written)

    def under_assumptions(
        self, given: Sequence[Assumption], block: tuple[str, ...], written: int
    ) -> None:
        """The property's claims as implications: a run that satisfies its assumptions
        (read from the first tick on) satisfies the claim; and a block of the assumptions
        alone, whose error is a run that satisfies them."""
        formula = " && ".join(f"({spin_formula(a.formula, self.bit)})" for a in given)
        assumed = f"(!ticked U (ticked && ({formula})))"
        for k in range(written, len(self.claims)):
            m = _CLAIM.fullmatch(self.claims[k])
            assert m is not None, self.claims[k]
            self.claims[k] = f"ltl {m.group(1)} {{ {assumed} -> ({m.group(2)}) }}"
        self.claims.append(f"ltl {block[-1]} {{ !{assumed} }}")

    def property_claims(self, prop: Property, block: tuple[str, ...]) -> None:
        if prop.kind == "invariant":
            self.invariant(prop, block)
        elif prop.kind == "reachable":
            self.reachable(prop, block)
        elif prop.kind == "response":
            self.response(prop, block)
        elif prop.kind == "precedence":
            self.precedence(prop, block)
        elif prop.kind in ("leads_to", "ltl"):
            self.temporal(prop, block)
        else:
            raise UnsupportedSpecError(f"property {prop.name}: {prop.kind} has no Promela form")

    def invariant(self, prop: Property, block: tuple[str, ...]) -> None:
        base = block[0]
        pred = self.m.formula(prop.parts[""])
        reads = bool(ex.names(prop.parts[""]) & self.m.inputs_set)
        if self.m.expose:
            guard = "(ticked && !inv)" if reads else "ticked"
            self.claims.append(f"ltl {base} {{ [] ({guard} -> {pred}) }}")
            return
        ok = disj(["inv", pred]) if reads else pred
        self.declarations.append(
            f"bit ok_{base} = 1;  /* invariant {prop.name} held on the tick */"
        )
        self.monitors.append(f"if :: ({ok}) -> ok_{base} = 1 :: else -> ok_{base} = 0 fi;")
        self.claims.append(f"ltl {base} {{ [] ok_{base} }}")

    def reachable(self, prop: Property, block: tuple[str, ...]) -> None:
        base = block[0]
        part = self.m.part(prop.parts[""])
        avoid = prop.parts.get("avoiding")
        if avoid is not None:
            # A sticky bit: some earlier tick satisfied 'avoiding', so the target no longer counts.
            self.declarations.append(
                f"bit gone_{base} = 0;  /* reachable {prop.name}: an avoided tick has passed */"
            )
            part = conj([part, f"!gone_{base}"])
        if self.m.expose and avoid is None:  # the sticky bit needs the tick's own order
            self.claims.append(f"ltl {base} {{ [] !(ticked && {part}) }}")
        else:
            self.declarations.append(
                f"bit at_{base} = 0;  /* reachable {prop.name} holds on the tick */"
            )
            self.monitors.append(
                f"if :: ({part}) -> at_{base} = 1 :: else -> at_{base} = 0 fi;"
            )
            self.claims.append(f"ltl {base} {{ [] !at_{base} }}")
        if avoid is not None:
            self.monitors.append(
                f"if :: ({self.m.part(avoid)}) -> gone_{base} = 1 :: else fi;"
            )

    def response(self, prop: Property, block: tuple[str, ...]) -> None:
        base = block[0]
        a, b = self.m.part(prop.parts["if"]), self.m.part(prop.parts["then"])
        within = prop.within or 0
        self.declarations.append(f"bit bad_{base} = 0;  /* response {prop.name} violated */")
        self.declarations.append(f"bit trig_{base} = 0;  /* its 'if' has held */")
        if within == 0:
            self.monitors.append(f"if :: ({conj([a, negate(b)])}) -> bad_{base} = 1 :: else fi;")
        else:
            none = within + 1
            self.declarations.append(
                f"{int_type(none)} m_{base} = {none};  "
                f"/* ticks since the oldest open 'if' ({none}: none open) */"
            )
            self.monitors += [
                "if",
                f":: bad_{base} -> skip",
                ":: else ->",
                "  if",
                f"  :: ({b}) -> m_{base} = {none}",
                "  :: else ->",
                "    if",
                f"    :: m_{base} == {none} -> if :: ({a}) -> m_{base} = 0 :: else fi",
                f"    :: else -> m_{base} = m_{base} + 1",
                "    fi;",
                f"    if :: m_{base} == {within} -> bad_{base} = 1 :: else fi",
                "  fi",
                "fi;",
            ]
        self.monitors.append(f"if :: ({a}) -> trig_{base} = 1 :: else fi;")
        self.claims.append(f"ltl {block[0]} {{ [] !bad_{base} }}")
        self.claims.append(f"ltl {block[1]} {{ [] !trig_{base} }}")

    def precedence(self, prop: Property, block: tuple[str, ...]) -> None:
        base = block[0]
        before, then = self.m.part(prop.parts["before"]), self.m.part(prop.parts["then"])
        self.declarations.append(f"bit bad_{base} = 0;  /* precedence {prop.name} violated */")
        self.declarations.append(f"bit seen_{base} = 0;  /* its 'before' has held */")
        self.declarations.append(f"bit trig_{base} = 0;  /* its 'then' has held */")
        self.monitors += [
            "if",
            f":: ({conj([then, f'!seen_{base}'])}) -> bad_{base} = 1",
            f":: else -> if :: ({before}) -> seen_{base} = 1 :: else fi",
            "fi;",
            f"if :: ({then}) -> trig_{base} = 1 :: else fi;",
        ]
        self.claims.append(f"ltl {block[0]} {{ [] !bad_{base} }}")
        self.claims.append(f"ltl {block[1]} {{ [] !trig_{base} }}")

    def temporal(self, prop: Property, block: tuple[str, ...]) -> None:
        base = block[0]
        claim = spin_formula(prop.formula, self.bit)  # exported: under no assumption
        # From the first tick on: before it, every bit is 0 and means nothing.
        self.claims.append(f"ltl {base} {{ !ticked U (ticked && ({claim})) }}")
        if prop.kind == "leads_to":
            trigger = self.m.part(prop.parts["if"])
            self.declarations.append(f"bit trig_{base} = 0;  /* its 'if' has held */")
            self.monitors.append(f"if :: ({trigger}) -> trig_{base} = 1 :: else fi;")
            self.claims.append(f"ltl {block[1]} {{ [] !trig_{base} }}")

    def bit(self, atom: Atom) -> str:
        assert atom.expr is not None
        return self.atom_bit[ex.unparse(atom.expr)]

    # ------------------------------------------------------------------ prev values

    def used_prev(self, claims: str, monitors: str) -> list[PrevVar]:
        m = self.m
        prev_vars: list[PrevVar] = [("ps", "st", int_type(self.n_states - 1))]
        prev_vars += [
            (f"pc_{ident(t.name)}", f"c_{ident(t.name)}", int_type(t.saturation))
            for t in m.timers
        ]
        prev_vars += [
            (
                f"po_{ident(m.out_names[k])}",
                f"o_{ident(m.out_names[k])}",
                int_type(len(m.mem_values[k]) - 1),
            )
            for k in m.memory
        ]
        return [
            (v, src, typ)
            for v, src, typ in prev_vars
            if mentions(claims, v) or mentions(monitors, v)
        ]

    def prev_declarations(self, used_prev: list[PrevVar]) -> None:
        m = self.m
        init_of = {"st": self.initial}
        init_of |= {
            f"o_{ident(m.out_names[k])}": m.mem_index(k, m.initial_outputs[k]) for k in m.memory
        }
        for v, src, typ in used_prev:
            self.declarations.append(f"{typ} {v} = {init_of.get(src, 0)};  /* prev({src}) */")

    # ------------------------------------------------------------------ the tick

    def tick(self, used_prev: list[PrevVar], claims: str) -> list[str]:
        """The ``d_step`` of one tick: inputs taken, the rule, memory, monitors, forgetting."""
        m = self.m
        body: list[str] = [
            f"r_{ident(p.name)} = n_{ident(p.name)};" for p in m.inputs if p.size > 1
        ]
        body.append("inv = n_inv;")
        body += [f"{v} = {src};" for v, src, _ in used_prev]
        body.append("if")
        on_invalid = m.state_names.index(self.spec.on_invalid)
        resets = " ".join(f"c_{ident(t.name)} = 0;" for t in m.timers)
        body.append(f":: inv -> st = {on_invalid}; {resets}".rstrip())
        body.append(":: else ->")
        body += ["  " + line for line in self.rule()]
        body.append("fi;")
        return body + self.tick_end(used_prev, claims)

    def tick_end(self, used_prev: list[PrevVar], claims: str) -> list[str]:
        """After the state is chosen: memory, monitors, forgetting, the tick's mark."""
        body: list[str] = []
        for k in self.m.memory:
            body += self.memory_update(k)
        body += self.monitors
        body += self.forget(used_prev, claims)
        body.append("ticked = 1;")
        body.append(f'printf("{TICK_MARK}\\n")')
        return body

    @property
    def long_rule(self) -> bool:
        return len(self.spec.transitions) > RULE_CHUNK

    def tick_steps(self, used_prev: list[PrevVar], claims: str) -> list[list[str]]:
        """The tick as ``d_step`` bodies: one, or for a long rule the rule in chunks written
        into scratch variables (reading the tick's fresh choices), then one that commits them
        and runs the rest of the tick. Between the chunks every variable a claim reads keeps
        its value (a stutter, which the exported formulas, free of X, cannot see)."""
        if not self.long_rule:
            return [self.tick(used_prev, claims)]
        m = self.m
        fresh = _Fresh(self)
        on_invalid = m.state_names.index(self.spec.on_invalid)
        timers = [ident(t.name) for t in m.timers]
        resets = "".join(f" nc_{t} = 0;" for t in timers)
        prepare = ["nst = st;" + "".join(f" nc_{t} = c_{t};" for t in timers)]
        prepare.append(f"if :: n_inv -> nst = {on_invalid};{resets} taken = 1")
        prepare.append(":: else ->")
        prepare += ["  " + line for line in fresh.timers()]
        prepare.append("fi;")
        chunks = fresh.transitions()
        commit = [f"r_{ident(p.name)} = n_{ident(p.name)};" for p in m.inputs if p.size > 1]
        commit.append("inv = n_inv;")
        commit += [f"{v} = {src};" for v, src, _ in used_prev]
        commit.append("st = nst; nst = 0;")
        commit += [f"c_{ident(t.name)} = nc_{ident(t.name)}; nc_{ident(t.name)} = 0;"
                   for t in m.timers]
        commit.append("taken = 0;")
        return [prepare, *chunks, commit + self.tick_end(used_prev, claims)]

    def rule(self) -> list[str]:
        """Timers count, then the first enabled transition is taken."""
        m, spec = self.m, self.spec
        inner: list[str] = []
        for t in m.timers:
            w = m.rule(spec.timers[t.name].while_)
            sat = t.saturation
            if sat == 0:
                inner.append(f"c_{ident(t.name)} = 0;")
            else:
                c = f"c_{ident(t.name)}"
                inner.append(f"if :: ({w}) -> {c} = ({c} < {sat} -> {c} + 1 : {sat})"
                             f" :: else -> {c} = 0 fi;")
        for tr in spec.transitions:
            src = index_in("st", [m.state_names.index(s) for s in tr.sources], self.n_states)
            cond = conj(["!taken", src, m.rule(tr.when)])
            if cond == FALSE:
                inner.append(f"/* {tr.name}: never enabled */")
                continue
            target = m.state_names.index(tr.target)
            action = [f"st = {target}", "taken = 1", *(f"c_{ident(r)} = 0" for r in tr.reset)]
            inner.append(f"/* {tr.name} */")
            inner.append(f"if :: ({cond}) -> {'; '.join(action)} :: else fi;")
        inner.append("taken = 0")
        return inner

    def memory_update(self, k: int) -> list[str]:
        """The remembered output ``k`` after the tick, by the state entered."""
        m = self.m
        name = m.out_names[k]
        by_value: dict[str, list[int]] = {}
        computed: list[tuple[int, Any]] = []
        for s, st in enumerate(self.spec.states.values()):
            v = st.outputs[name]
            if isinstance(v, Hold):
                continue
            if isinstance(v, str | float | bool):
                by_value.setdefault(str(m.mem_index(k, v)), []).append(s)
            else:
                computed.append((s, v))
        options = [
            f":: {index_in('st', states, self.n_states)} -> o_{ident(name)} = {idx}"
            for idx, states in by_value.items()
        ]
        for s, v in computed:
            for j, value in enumerate(m.mem_values[k]):
                cond = m.leaf(ex.Compare((v, output_node(value)), ("==",)))
                if cond != FALSE:
                    options.append(f":: (st == {s} && {cond}) -> o_{ident(name)} = {j}")
        return ["if " + " ".join(options) + " :: else fi;"] if options else []

    def forget(self, used_prev: list[PrevVar], claims: str) -> list[str]:
        """Reset what no ``ltl`` block reads, so that ticks differing only there merge."""
        out: list[str] = []
        for p in self.m.inputs:
            if p.size > 1:
                out.append(f"n_{ident(p.name)} = 0;")
                if not mentions(claims, f"r_{ident(p.name)}"):
                    out.append(f"r_{ident(p.name)} = 0;")
        out.append("n_inv = 0;")
        if not mentions(claims, "inv"):
            out.append("inv = 0;")
        out += [f"{v} = 0;" for v, _, _ in used_prev if not mentions(claims, v)]
        return out

    # ------------------------------------------------------------------ the process

    def process(self, steps: list[list[str]]) -> list[str]:
        lines = ["", "active proctype supervisor() {", "  do", "  :: atomic {"]
        choices = [p for p in self.m.inputs if p.size > 1]
        for idx, p in enumerate(choices):
            opts = " ".join(f":: n_{ident(p.name)} = {k}" for k in range(p.size))
            if idx == len(choices) - 1:
                opts += " :: n_inv = 1"
            lines.append(f"       if {opts} fi;")
        if not choices:
            lines.append("       if :: n_inv = 0 :: n_inv = 1 fi;")
        for body in steps:
            lines.append("       d_step {")
            lines += ["         " + line for line in body]
            lines.append("       }")
        lines += ["     }", "  od", "}", ""]
        return lines

    def trailer(self) -> list[str]:
        lines = [f"/* {p.name} ({p.kind}): {_comment(p)} */" for p in self.m.properties]
        lines += [
            f"/* {p.name} ({p.kind}): not exported ("
            + ("judged from the initial configuration, which is no tick here" if p.include_initial
               else "past operators or X have no SPIN form; assumptions are not exported")
            + ") */"
            for p in self.m.skipped
        ]
        return lines + self.claims


def _describe_regions(p: InputPartition) -> str:
    if not p.cuts:
        return ", ".join(f"{k} {show(v)}" for k, v in enumerate(p.representatives))
    parts = []
    for k, rep in enumerate(p.representatives):
        lo = "min" if k == 0 else repr(p.cuts[k - 1])
        hi = "max" if k == len(p.cuts) else repr(p.cuts[k])
        parts.append(f"{k} [{lo}, {hi}) e.g. {rep!r}")
    return "; ".join(parts)


def _comment(p: Property) -> str:
    text = "; ".join(f"{k}: {v}" if k else v for k, v in p.texts.items())
    if p.kind == "response":
        text += f"; within {p.within} ticks"
    return text.replace("*/", "* /")


def to_promela(
    spec: Spec,
    properties: Sequence[Property] | None = None,
    *,
    expose: bool = False,
    with_assumptions: bool = False,
) -> str:
    """The Promela model of ``spec``'s supervisor, with one ``ltl`` block per property.

    Parameters
    ----------
    spec
        A loaded spec.
    properties
        The properties to export; by default the spec's own (:func:`parse_properties`).
        Kinds outside :data:`EXPORTED_KINDS` are listed in a comment, not exported.
    expose
        Write invariants and reachability properties as ``ltl`` formulas over the tick's
        variables (inputs' regions, ``inv``, prev values), which then stay in SPIN's state;
        by default each is a bit the tick computes, and its block reads the bit (fewer states).
    with_assumptions
        Also export the properties checked under assumptions SPIN can say (no past operators
        or X): each claim as an implication from its assumptions, and a block of the
        assumptions alone (see :func:`verify.spin.spin_verdicts`). Off by default: SPIN's
        translation of some fairness formulas takes minutes.

    Returns
    -------
    str
        Promela source for SPIN 6 (see the module docstring for its layout).

    Raises
    ------
    UnsupportedSpecError
        When a comparison cannot be partitioned exactly, a remembered real output is computed
        from inputs, or an output reads a timer (the cases ``taskvet check`` refuses too).
    """
    props = parse_properties(spec) if properties is None else tuple(properties)
    return PromelaWriter(PromelaModel(spec, props, expose, with_assumptions)).text()


class _Fresh:
    """A long rule over the tick's fresh choices (``n_``) and the timers' next counts
    (``nc_``), writing the state it chooses into ``nst``."""

    def __init__(self, w: PromelaWriter) -> None:
        self.w = w
        names = [ident(p.name) for p in w.m.inputs if p.size > 1]
        self.inputs = re.compile(r"\br_(" + "|".join(map(re.escape, names)) + r")\b") \
            if names else None

    def over_fresh(self, text: str) -> str:
        text = re.sub(r"\bc_", "nc_", text)
        return self.inputs.sub(r"n_\1", text) if self.inputs is not None else text

    def timers(self) -> list[str]:
        m, spec, out = self.w.m, self.w.spec, []
        for t in m.timers:
            c, sat = f"nc_{ident(t.name)}", t.saturation
            if sat == 0:
                out.append(f"{c} = 0;")
                continue
            w = self.over_fresh(m.rule(spec.timers[t.name].while_))
            out.append(f"if :: ({w}) -> {c} = ({c} < {sat} -> {c} + 1 : {sat}) :: else -> "
                       f"{c} = 0 fi;")
        return out

    def transitions(self) -> list[list[str]]:
        m, spec, n = self.w.m, self.w.spec, self.w.n_states
        lines: list[str] = []
        for tr in spec.transitions:
            src = index_in("st", [m.state_names.index(s) for s in tr.sources], n)
            cond = conj(["!taken", src, self.over_fresh(m.rule(tr.when))])
            if cond == FALSE:
                continue
            action = [f"nst = {m.state_names.index(tr.target)}", "taken = 1",
                      *(f"nc_{ident(r)} = 0" for r in tr.reset)]
            lines.append(f"if :: ({cond}) -> {'; '.join(action)} :: else fi;")
        return [lines[k : k + RULE_CHUNK] for k in range(0, len(lines), RULE_CHUNK)] or [["skip"]]

