"""Tuning: where a spec's parameters keep every property, exactly.

:func:`tune` splits a box of parameter values into the cells where ``taskvet check``'s
abstraction cannot change (:mod:`verify.tune.relations`, :mod:`verify.tune.axes`), checks one
representative per distinct abstraction (a duration's long timer cells all at once, from
folded graphs: :mod:`verify.tune.widen`), and merges the cells into each result's regions
(:mod:`verify.tune.regions`).

It imports ``automaton``, ``verify.logic`` and ``verify.check``.
"""

from verify.tune.axes import Bound, Edge
from verify.tune.box import BoxError, box_from, default_box
from verify.tune.regions import Region, ResultRegions, Tuning, tune_regions

__all__ = [
    "Bound",
    "BoxError",
    "Edge",
    "Region",
    "ResultRegions",
    "Tuning",
    "box_from",
    "default_box",
    "tune_regions",
]
