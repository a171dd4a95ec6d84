"""The Promela export of a spec and its cross-check with SPIN.

``syntax`` writes Promela's formulas and SPIN's LTL, ``model`` is the finite model the export
describes (region indices, remembered outputs, atoms as decision trees), ``render`` writes it
section by section, and ``runner`` builds SPIN's verifiers and reads their verdicts.
It imports ``automaton``, ``verify.logic`` and ``verify.check``'s conventions (same semantics).
"""

from verify.spin.model import EXPORTED_KINDS, block_names, exported
from verify.spin.render import TICK_MARK, to_promela
from verify.spin.runner import SpinError, SpinVerdict, compile_pan, spin_verdicts, verdict_table
from verify.spin.syntax import mangle, spin_formula

__all__ = [
    "EXPORTED_KINDS",
    "TICK_MARK",
    "SpinError",
    "SpinVerdict",
    "block_names",
    "compile_pan",
    "exported",
    "mangle",
    "spin_formula",
    "spin_verdicts",
    "to_promela",
    "verdict_table",
]
