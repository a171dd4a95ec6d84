"""The pictures of a tuning (matplotlib, the ``taskvet[tune]`` extra; SVG or PNG, the same
bytes for the same input): the verdict map over two parameters with the spec's own values
marked, and the Pareto front of misread motion against task time."""

from __future__ import annotations

from collections.abc import Mapping
from fractions import Fraction
from pathlib import Path
from typing import Any

from automaton.errors import MissingExtraError, TaskvetError
from verify.tune.regions import Tuning
from verify.tune.tradeoff import TradeOff

__all__ = ["PlotError", "front_plot", "verdict_map"]


class PlotError(TaskvetError, ValueError):
    """A picture that cannot be drawn (a suffix other than .svg/.png, too few parameters)."""


def _pyplot(out: Path) -> Any:
    if out.suffix.lower() not in (".png", ".svg"):
        raise PlotError(f"{out}: a plot is .png or .svg, got {out.suffix or 'no suffix'!r}")
    try:
        import matplotlib
    except ImportError as exc:
        raise MissingExtraError("taskvet tune --plot needs matplotlib", "tune") from exc
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    suffix = out.suffix.lower()[1:]
    meta = {"Date": None} if suffix == "svg" else {"Software": None}
    fig.savefig(out, format=suffix, dpi=110, metadata=meta)


def verdict_map(tuning: Tuning, out: str | Path, *, x: str, y: str,
                at: Mapping[str, Fraction], steps: int = 120) -> None:
    """How many results fail (or are vacuous) at each point of the ``x``-``y`` plane, the other
    parameters at ``at``; the spec's own values of x and y marked."""
    path = Path(out)
    plt = _pyplot(path)
    (x0, x1), (y0, y1) = tuning.box[x], tuning.box[y]
    xs = [x0 + (x1 - x0) * Fraction(k, steps - 1) for k in range(steps)]
    ys = [y0 + (y1 - y0) * Fraction(k, steps - 1) for k in range(steps)]
    grid = []
    for yv in ys:
        row = []
        for xv in xs:
            point = {**at, x: xv, y: yv}
            row.append(sum(r.status_at(point) != "holds" for r in tuning.results))
        grid.append(row)
    with plt.rc_context({"svg.hashsalt": "taskvet", "font.size": 8, "path.simplify": False}):
        fig, ax = plt.subplots(figsize=(5.0, 4.0))
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap="Reds",
                          extent=(float(x0), float(x1), float(y0), float(y1)),
                          interpolation="nearest", vmin=0)
        fig.colorbar(image, ax=ax, label="results that fail or are vacuous")
        spec_x, spec_y = tuning.spec.parameters[x].value, tuning.spec.parameters[y].value
        ax.plot([float(spec_x)], [float(spec_y)], marker="*", color="tab:blue", markersize=11,
                linestyle="none", label=f"spec: {x}={float(spec_x):g}, {y}={float(spec_y):g}")
        others = ", ".join(f"{p}={float(v):g}" for p, v in at.items() if p not in (x, y))
        ax.set_title(f"{tuning.spec.name}: verdicts" + (f" at {others}" if others else ""))
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.legend(loc="upper left", fontsize=7)
        fig.tight_layout()
        _save(fig, path)
        plt.close(fig)


def front_plot(trade: TradeOff, out: str | Path, *, period: float,
               spec_point: Mapping[str, Fraction] | None = None) -> None:
    """Misread-motion probability against expected task time (s), UI requests as colour; the
    Pareto front joined, the recommendation and the spec's own setting marked."""
    path = Path(out)
    plt = _pyplot(path)
    roles = trade.objectives
    if "misread" not in roles or "time" not in roles:
        raise PlotError("the spec's risks name no misread-motion probability (F misread) or "
                        "expected task ticks (expected: ticks), so there is no front to draw")
    mis, tim = roles["misread"], roles["time"]
    ui = roles.get("ui")
    xs = [s.values[tim] * period for s in trade.settings]
    ys = [s.values[mis] for s in trade.settings]
    cs = [s.values[ui] if ui else 0.0 for s in trade.settings]
    with plt.rc_context({"svg.hashsalt": "taskvet", "font.size": 8, "path.simplify": False}):
        fig, ax = plt.subplots(figsize=(5.0, 4.0))
        dots = ax.scatter(xs, ys, c=cs, cmap="viridis", s=18)
        if ui:
            fig.colorbar(dots, ax=ax, label=f"{ui} (expected per task)")
        front = sorted(trade.front, key=lambda k: xs[k])
        ax.plot([xs[k] for k in front], [ys[k] for k in front], color="black", linewidth=0.8,
                label="Pareto front")
        bound = next((r for r in trade.risks if r.name == mis), None)
        if bound is not None:
            ax.axhline(bound.bound, color="tab:red", linestyle="--", linewidth=0.8,
                       label=f"{mis} bound {bound.bound:g}")
        if trade.recommended is not None:
            k = trade.recommended
            ax.plot([xs[k]], [ys[k]], marker="o", markersize=9, fillstyle="none",
                    color="tab:red", linestyle="none", label="recommended")
        if spec_point is not None:
            for k, s in enumerate(trade.settings):
                if all(s.point[p] == v for p, v in spec_point.items() if p in s.point):
                    ax.plot([xs[k]], [ys[k]], marker="*", markersize=11, color="tab:blue",
                            linestyle="none", label="spec's own values")
        ax.set_xlabel("expected task time (s)")
        ax.set_ylabel(f"P({mis})")
        ax.legend(loc="best", fontsize=7)
        fig.tight_layout()
        _save(fig, path)
        plt.close(fig)
