"""The product chain in the PRISM language, and its risks as PRISM properties, so that Storm or
PRISM can recompute every number.

PRISM labels states, while risks speak of ticks; the exported chain's states are therefore the
product's transitions' targets together with the atoms of the tick that led there
(``s`` numbers them; state 0 is the start, before any tick). A tick's reward is a state reward
of the state it leads to, so ``R{"r"}=? [F "goal"]`` sums the ticks before the goal tick, as
:func:`~verify.risk.solve.expected_reward` does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from verify.risk.analysis import RiskResult
from verify.risk.product import Product
from verify.risk.risks import REWARDS, Risk

__all__ = ["export_prism"]


def _label(text: str, index: dict[str, int]) -> str:
    return f"atom{index[text]}"


def export_prism(
    product: Product, results: tuple[RiskResult, ...], base: str | Path
) -> tuple[Path, Path]:
    """Write ``BASE.prism`` and ``BASE.props``; return both paths."""
    chain = product.chain
    loop = (chain.source == product.done).astype(np.int64)
    keys = np.stack([chain.target, product.bits, loop], axis=1)
    lifted, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.ravel() + 1  # 0 is the start
    n = lifted.shape[0] + 1
    # the lifted state of each transition's target, and its successors: the transitions
    # out of that target
    order = np.argsort(chain.source, kind="stable")
    first = np.searchsorted(chain.source[order], np.arange(chain.n))
    last = np.searchsorted(chain.source[order], np.arange(chain.n), side="right")
    lines = ["// taskvet risk product: supervisor x perception error model x task model"]
    lines += ["dtmc", ""]
    lines.append(f"module product\n  s : [0..{n - 1}] init 0;")

    def command(state: int, origin: int) -> str:
        picks = order[first[origin] : last[origin]]
        branches = " + ".join(
            f"{float(chain.probability[k])!r}:(s'={int(inverse[k])})" for k in picks
        )
        return f"  [] s={state} -> {branches};"

    lines.append(command(0, 0))
    for k, (target, _bits, _loop) in enumerate(lifted):
        lines.append(command(k + 1, int(target)))
    lines.append("endmodule\n")
    texts = list(product.atoms)
    index = {t: k for k, t in enumerate(texts)}
    for t, k in index.items():
        members = [j + 1 for j, (_t, bits, _l) in enumerate(lifted) if (int(bits) >> k) & 1]
        lines.append(f'label "atom{k}" = {_states(members)};  // {t}')
    end = [j + 1 for j, (t, _b, lp) in enumerate(lifted) if int(t) == product.done and not lp]
    after = [j + 1 for j, (_t, _b, lp) in enumerate(lifted) if lp]
    lines.append(f'label "end" = {_states(end)};  // the tick that ends the task')
    lines.append(f'label "after_end" = {_states(after)};')
    for name, atom in REWARDS.items():
        if atom in index:
            k = index[atom]
            members = [j + 1 for j, (_t, bits, _l) in enumerate(lifted) if (int(bits) >> k) & 1]
            lines.append(f'\nrewards "{name}"')
            lines += [f"  s={m} : 1;" for m in members]
            lines.append("endrewards")
    base = Path(base)
    model_path, props_path = base.with_suffix(".prism"), base.with_suffix(".props")
    model_path.write_text("\n".join(lines) + "\n")
    props_path.write_text("".join(_property(r.risk, index) + "\n" for r in results if r.risk))
    return model_path, props_path


def _states(members: list[int]) -> str:
    """The set ``members`` of ``s`` as runs of consecutive numbers, joined as a balanced tree:
    a flat disjunction of thousands of terms nests as deep as it is long in the parsers of
    Storm and PRISM (Storm's stops at a depth of 10,000)."""
    runs: list[str] = []
    start = prev = None
    for m in sorted(members):
        if prev is not None and m == prev + 1:
            prev = m
            continue
        if start is not None:
            runs.append(_run(start, prev))
        start = prev = m
    if start is not None:
        runs.append(_run(start, prev))
    return _balanced(runs) if runs else "false"


def _run(lo: int, hi: int | None) -> str:
    return f"s={lo}" if hi == lo else f"(s>={lo} & s<={hi})"


def _balanced(terms: list[str]) -> str:
    if len(terms) == 1:
        return terms[0]
    mid = len(terms) // 2
    return f"({_balanced(terms[:mid])} | {_balanced(terms[mid:])})"


def _property(risk: Risk, index: dict[str, int]) -> str:
    right = f'"{_label(risk.right, index)}"'
    step = f"<={risk.within}" if risk.within is not None else ""
    if risk.kind == "expected":
        assert risk.reward is not None
        return f'"{risk.name}": R{{"{risk.reward}"}}=? [ F ({right} | "end") ]'
    if risk.operator == "F":
        return f'"{risk.name}": P=? [ F{step} {right} ]'
    if risk.operator == "G":
        return f'"{risk.name}": P=? [ G{step} ({right} | s=0 | "after_end") ]'
    assert risk.left is not None
    left = f'"{_label(risk.left, index)}"'
    return f'"{risk.name}": P=? [ ({left} | s=0) U{step} {right} ]'
