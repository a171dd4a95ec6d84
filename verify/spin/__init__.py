"""The Promela export of a spec and its cross-check with SPIN.

It imports ``automaton``, ``verify.logic`` and ``verify.check``.
"""

from verify.spin.promela import (
    EXPORTED_KINDS,
    SpinVerdict,
    block_names,
    compile_pan,
    exported,
    spin_verdicts,
    to_promela,
)

__all__ = [
    "EXPORTED_KINDS",
    "SpinVerdict",
    "block_names",
    "compile_pan",
    "exported",
    "spin_verdicts",
    "to_promela",
]
