"""The automaton as a Graphviz DOT graph.

>>> from automaton import load
>>> dot = to_dot(load("specs/pick_and_place.yaml"))
>>> dot.splitlines()[0]
'digraph "pick_and_place" {'
>>> '"I" -> "GTR"' in dot
True
"""

from __future__ import annotations

from .model import Component, Spec, Transition

__all__ = ["to_dot"]


def _quote(*lines: str) -> str:
    """A DOT string; several lines are joined with DOT's own line break."""
    escaped = (line.replace("\\", "\\\\").replace('"', '\\"') for line in lines)
    return '"' + "\\n".join(escaped) + '"'


def to_dot(spec: Spec) -> str:
    """DOT text: one node per state, one edge per (transition, source state).

    Edge labels carry the transition's name, its guard and the timers it resets; the
    ``on_invalid`` state is drawn with a dashed edge from an ``invalid sample`` note.
    A composed spec is drawn as its components, each a cluster of its own states and
    transitions (its guards as written), not as their product.
    """
    if spec.components:
        return _components_dot(spec)
    lines = [
        f"digraph {_quote(spec.name)} {{",
        "  rankdir=LR;",
        '  node [shape=circle, fontname="Helvetica"];',
        '  edge [fontname="Helvetica", fontsize=10];',
        '  __start [shape=point, label=""];',
    ]
    for state in spec.states.values():
        attrs = ["shape=doublecircle"] if state.final else []
        if state.description:
            attrs.append(f"tooltip={_quote(state.description)}")
        suffix = f" [{', '.join(attrs)}]" if attrs else ""
        lines.append(f"  {_quote(state.name)}{suffix};")
    lines.append(f"  __start -> {_quote(spec.initial_state)};")
    lines.append('  __invalid [shape=note, label="invalid sample"];')
    lines.append(f"  __invalid -> {_quote(spec.on_invalid)} [style=dashed];")
    for tr in spec.transitions:
        label = _label(tr)
        for src in tr.sources:
            lines.append(f"  {_quote(src)} -> {_quote(tr.target)} [label={label}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _components_dot(spec: Spec) -> str:
    lines = [
        f"digraph {_quote(spec.name)} {{",
        "  rankdir=LR; compound=true;",
        '  node [shape=circle, fontname="Helvetica"];',
        '  edge [fontname="Helvetica", fontsize=10];',
    ]
    for i, c in enumerate(spec.components):
        lines += [f"  {line}" for line in _cluster(i, c)]
    lines.append("}")
    return "\n".join(lines) + "\n"


def _cluster(i: int, c: Component) -> list[str]:
    """One component as a DOT cluster; its node names are prefixed to keep clusters apart."""
    def node(state: str) -> str:
        return _quote(f"{c.name}.{state}")

    kind = "environment model" if c.environment else "ships"
    choice = ", any enabled transition" if c.choice else ""
    lines = [
        f"subgraph cluster_{i} {{",
        f"  label={_quote(f'{c.name} ({kind}{choice})')};",
        f"  style={'dashed' if c.environment else 'solid'};",
        f'  __start{i} [shape=point, label=""];',
    ]
    for state in c.states.values():
        shape = ", shape=doublecircle" if state.final else ""
        lines.append(f"  {node(state.name)} [label={_quote(state.name)}{shape}];")
    lines.append(f"  __start{i} -> {node(c.initial_state)};")
    if c.on_invalid is not None:
        lines.append(f'  __invalid{i} [shape=note, label="invalid sample"];')
        lines.append(f"  __invalid{i} -> {node(c.on_invalid)} [style=dashed];")
    for u in c.updates:
        tr = u.transition
        label = _label(tr, tuple(f"{v} := {text}" for v, _, text in u.sets))
        for src in tr.sources:
            lines.append(f"  {node(src)} -> {node(tr.target)} [label={label}];")
    lines.append("}")
    return lines


def _label(tr: Transition, sets: tuple[str, ...] = ()) -> str:
    """A transition's edge label: its name and guard, then what it sets and resets."""
    parts = [f"{tr.name}: {tr.when_text}"]
    if sets:
        parts.append("/ " + ", ".join(sets))
    if tr.reset:
        parts.append(f"/ reset {', '.join(tr.reset)}")
    return _quote(*parts)
