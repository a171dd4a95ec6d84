"""Specs whose ``check --json`` (but for ``seconds``) is pinned in ``unchanged.json``.

``python -m tests.verify.check.unchanged_cases`` (with the code to pin first on the path)
writes the file; :mod:`tests.verify.check.test_unchanged` compares today's code with it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tests.paths import ROOT, SPEC
from verify.check.checker import check

GOLDEN = Path(__file__).with_name("unchanged.json")

# Mutants of the bundled spec: failing invariants, responses and precedences with their
# shortest counterexamples, and failing liveness under the three assumptions with lassos.
MUTANTS = {
    "boundary": (
        "    when: alpha <= T_l\n  - name: ack_error",
        "    when: alpha < T_l\n  - name: ack_error",
    ),
    "early_ui": ("when: band > M_tol", "when: band >= M_tol"),
    "grasp_anywhere": ("to: G, when: held >= T_conf and at_goal,", "to: G, when: held >= T_conf,"),
    "end_from_gtt": ("{name: end, from: R, to: End", "{name: end, from: [R, GTT], to: End"),
    "no_ack": ("    when: user == ack\n    reset: [band]", "    when: false\n    reset: [band]"),
    "ack_to_err": ("    from: ERR\n    to: UI\n", "    from: ERR\n    to: ERR\n"),
}


def cases() -> dict[str, str]:
    """Spec texts by file name."""
    text = SPEC.read_text()
    tiny = (ROOT / "tests/verify/report/tiny.yaml").read_text()
    out = {"pick_and_place.yaml": text, "tiny.yaml": tiny}
    for name, (old, new) in MUTANTS.items():
        assert old in text, name
        out[f"pick_and_place_{name}.yaml"] = text.replace(old, new)
    return out


def results(name: str, text: str) -> dict[str, Any]:
    from automaton import loads

    got = check(loads(text, name)).to_json()
    del got["seconds"]
    return got


if __name__ == "__main__":
    pinned = {name: results(name, text) for name, text in cases().items()}
    GOLDEN.write_text(json.dumps(pinned, indent=1, sort_keys=True) + "\n")
