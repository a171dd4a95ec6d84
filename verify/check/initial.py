"""The initial configuration as a tick: an abstraction seen from before the first sample,
for the properties judged from there on (``include_initial``)."""

from __future__ import annotations

import dataclasses

from verify.check.abstraction import INVALID, Abstraction, Edge

__all__ = ["from_start"]


def from_start(a: Abstraction) -> Abstraction:
    """``a`` seen from before the first sample: a configuration 0 of its own, the start, whose
    one edge enters the initial configuration. That edge is the initial configuration as a
    tick: no sample was read (like an invalid tick: no input has a value), the state is the
    initial state, every timer is at zero and every output has the initial state's value (a
    constant: the loader requires it). Every other configuration and edge is ``a``'s, one
    index further on."""
    spec = a.sup.spec
    first = a.configs[0]
    initial = spec.states[spec.initial_state]
    outputs = tuple(initial.outputs[name] for name in spec.outputs)
    entry = Edge(INVALID, 1, -1, outputs)  # type: ignore[arg-type]
    return dataclasses.replace(
        a,
        configs=[first, *a.configs],
        edges=[[entry], *([e._replace(target=e.target + 1) for e in es] for es in a.edges)],
        parent=[(-1, -1), (0, 0), *((i + 1, k) for i, k in a.parent[1:])],
        work=None,
        origin=None,
        start=True,
        table=None,  # the search's columns describe a's edges, not these
    )
