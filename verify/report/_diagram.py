"""The automaton as a Graphviz diagram made to be read in a report.

Unlike :func:`automaton.graph.to_dot` (one edge per source state), a transition that leaves
from more than three states is drawn once, from a small ``any`` box naming the states it
excludes, and long guards wrap, so every state and guard stays legible on one page.
"""

from __future__ import annotations

import textwrap

from automaton import Spec
from automaton.graph import to_dot

from ._svg import state_colour


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _label(*lines: str) -> str:
    wrapped = [w for line in lines for w in textwrap.wrap(line, 34) or [""]]
    return _q("\\n".join(wrapped)).replace("\\\\n", "\\n")


def report_dot(spec: Spec) -> str:
    """DOT text of the report's diagram (a composed spec's: its components, one cluster each)."""
    if spec.components:
        return to_dot(spec)
    names = spec.state_names
    out = [
        f"digraph {_q(spec.name)} {{",
        "  rankdir=TB; nodesep=0.3; ranksep=0.45;",
        '  node [shape=circle, style=filled, fontname="Helvetica", fontsize=12];',
        '  edge [fontname="Helvetica", fontsize=9];',
        '  __start [shape=point, label="", style=solid];',
    ]
    for s in spec.states.values():
        shape = "doublecircle" if s.final else "circle"
        out.append(f"  {_q(s.name)} [shape={shape}, fillcolor={_q(state_colour(names, s.name))}];")
    out.append(f"  __start -> {_q(spec.initial_state)};")
    out.append('  __invalid [shape=note, style=solid, label="invalid sample", fontsize=9];')
    out.append(f"  __invalid -> {_q(spec.on_invalid)} [style=dashed];")
    for tr in spec.transitions:
        parts = [f"{tr.index}. {tr.name}: {tr.when_text}"]
        if tr.reset:
            parts.append(f"/ reset {', '.join(tr.reset)}")
        label = _label(*parts)
        if len(tr.sources) > 3:
            left = [n for n in names if n not in tr.sources]
            text = "any" + (f" except {', '.join(left)}" if left else "")
            node = f"__any{tr.index}"
            out.append(f'  {node} [shape=box, style="rounded,dashed", fontsize=9, '
                       f"label={_label(text)}];")
            out.append(f"  {node} -> {_q(tr.target)} [label={label}];")
            continue
        for src in tr.sources:
            out.append(f"  {_q(src)} -> {_q(tr.target)} [label={label}];")
    out.append("}")
    return "\n".join(out) + "\n"
