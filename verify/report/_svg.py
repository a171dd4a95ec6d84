"""Plots as small, deterministic SVG text (no ids, no dates): timelines, reliability, confusion.

Drawn from the report's JSON data only, so the page can be re-rendered from ``report.json``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from html import escape
from typing import Any

STATE_COLOURS = (
    "#d9d9d9", "#9ecae1", "#3182bd", "#a1d99b", "#31a354", "#fdd0a2", "#fb6a4a", "#fdae6b",
    "#bcbddc", "#c7e9c0", "#fdd49e", "#d4b9da",
)
LINE_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")


def _f(x: float) -> str:
    return f"{x:.2f}".rstrip("0").rstrip(".")


def state_colour(names: Sequence[str], state: str) -> str:
    """The band colour of ``state`` (its index in the spec's state order)."""
    k = list(names).index(state) if state in names else len(names)
    return STATE_COLOURS[k % len(STATE_COLOURS)]


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    return float(v) if math.isfinite(v) else None


def timeline(
    steps: Sequence[Mapping[str, Any]],
    *,
    states: Sequence[str],
    real_inputs: Mapping[str, tuple[float, float]],
    real_outputs: Mapping[str, tuple[float, float]],
    thresholds: Mapping[str, Sequence[tuple[str, float]]],
    loop_start: int | None = None,
    title: str = "",
) -> str:
    """A counterexample's timeline: real inputs with the thresholds they are compared with,
    the states as coloured bands, real outputs (e.g. the speed scale of alpha * u_max)."""
    t = _Timeline(steps, states)
    out = t.header(title)
    y0 = t.top
    layout = [("inputs", y0), ("states", y0 + t.panel_h + t.gap),
              ("outputs", y0 + t.panel_h + t.gap + t.band_h + t.gap)]
    panels = {"inputs": real_inputs, "outputs": real_outputs}
    for name, ytop in layout:
        if name == "states":
            out += t.state_band(ytop)
        else:
            out += t.panel(name, ytop, panels[name], thresholds)
    out += t.footer(layout[-1][1] + t.panel_h, loop_start)
    return "\n".join(out) + "\n"


class _Timeline:
    """The geometry of one timeline and its parts, each rendered as SVG lines."""

    left, right, width = 70, 20, 760
    panel_h, band_h, gap = 110, 26, 26
    top = 28

    def __init__(self, steps: Sequence[Mapping[str, Any]], states: Sequence[str]) -> None:
        self.steps, self.states = steps, states
        self.n = max(len(steps), 1)
        self.plot_w = self.width - self.left - self.right
        self.height = self.top + 2 * self.panel_h + self.band_h + 3 * self.gap + 30
        self.dx = self.plot_w / self.n

    def x(self, k: float) -> float:
        return self.left + k * self.dx

    def header(self, title: str) -> list[str]:
        width, height = self.width, self.height
        out = [
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
            f'viewBox="0 0 {width} {height}" role="img" '
            f'font-family="Helvetica, Arial, sans-serif" font-size="11">',
            f"<title>{escape(title or 'timeline')}</title>",
            f'<rect x="0" y="0" width="{width}" height="{height}" fill="#ffffff"/>',
        ]
        if title:
            out.append(f'<text x="{self.left}" y="16" font-size="13" font-weight="bold">'
                       f"{escape(title)}</text>")
        return out

    def state_band(self, ytop: float) -> list[str]:
        x, dx, band_h = self.x, self.dx, self.band_h
        out = [f'<text x="{self.left - 6}" y="{_f(ytop + band_h / 2 + 4)}" '
               f'text-anchor="end">state</text>']
        for k, s in enumerate(self.steps):
            st = str(s.get("state", ""))
            out.append(
                f'<rect x="{_f(x(k))}" y="{ytop}" width="{_f(dx)}" height="{band_h}" '
                f'fill="{state_colour(self.states, st)}" stroke="#ffffff" stroke-width="0.5"/>'
            )
            if dx >= 18:
                out.append(f'<text x="{_f(x(k) + dx / 2)}" y="{_f(ytop + band_h / 2 + 4)}" '
                           f'text-anchor="middle" font-size="9">{escape(st)}</text>')
        return out

    def _range(self, name: str, series: Mapping[str, tuple[float, float]]) -> tuple[float, float]:
        lo = min((r[0] for r in series.values()), default=0.0)
        hi = max((r[1] for r in series.values()), default=1.0)
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
            values = [v for s in self.steps for v in (
                _number(s.get(name, {}).get(k)) for k in series) if v is not None]
            lo, hi = (min(values), max(values)) if values else (0.0, 1.0)
            if hi <= lo:
                lo, hi = lo - 0.5, hi + 0.5
        return lo, hi

    def panel(
        self,
        name: str,
        ytop: float,
        series: Mapping[str, tuple[float, float]],
        thresholds: Mapping[str, Sequence[tuple[str, float]]],
    ) -> list[str]:
        left, plot_w, panel_h = self.left, self.plot_w, self.panel_h
        out = [f'<rect x="{left}" y="{ytop}" width="{plot_w}" height="{panel_h}" '
               f'fill="none" stroke="#999999"/>']
        lo, hi = self._range(name, series)

        def y(v: float) -> float:
            return ytop + panel_h - (v - lo) / (hi - lo) * panel_h

        for v in (lo, hi):
            out.append(f'<text x="{left - 6}" y="{_f(y(v) + 4)}" text-anchor="end">'
                       f"{_f(v)}</text>")
        if name == "inputs":
            for k, (pname, value) in enumerate(
                sorted({t for ts in thresholds.values() for t in ts}, key=lambda t: t[1])
            ):
                if lo <= value <= hi:
                    out.append(f'<line x1="{left}" x2="{left + plot_w}" y1="{_f(y(value))}" '
                               f'y2="{_f(y(value))}" stroke="#555555" stroke-dasharray="4 3"/>')
                    out.append(f'<text x="{left + plot_w - 4 - 60 * k}" y="{_f(y(value) - 3)}" '
                               f'text-anchor="end" fill="#333333">'
                               f"{escape(pname)} = {value:g}</text>")
        for j, var in enumerate(series):
            out += self._line(name, var, index=j, ytop=ytop, bounds=(lo, hi), y=y)
        out.append(f'<text x="{left - 6}" y="{ytop + panel_h / 2 + 4}" text-anchor="end" '
                   f'fill="#666666">{name}</text>')
        return out

    def _line(
        self, name: str, var: str, *, index: int, ytop: float, bounds: tuple[float, float],
        y: Any,
    ) -> list[str]:
        j = index
        x, dx = self.x, self.dx
        lo, hi = bounds
        colour = LINE_COLOURS[j % len(LINE_COLOURS)]
        key = "inputs" if name == "inputs" else "outputs"
        points: list[str] = []
        misses: list[int] = []
        for k, s in enumerate(self.steps):
            got = _number(s.get(key, {}).get(var))
            if got is None:
                misses.append(k)
                continue
            v = min(max(got, lo), hi)
            points.append(f"{_f(x(k))},{_f(y(v))} {_f(x(k + 1))},{_f(y(v))}")
        out = []
        if points:
            out.append(f'<polyline fill="none" stroke="{colour}" stroke-width="2" '
                       f'points="{" ".join(points)}"/>')
        for k in misses:
            out.append(f'<text x="{_f(x(k) + dx / 2)}" y="{_f(ytop + self.panel_h / 2)}" '
                       f'text-anchor="middle" fill="{colour}">?</text>')
        label = var + (" (scale of alpha·u_max)" if name == "outputs" and var == "speed"
                       else "")
        out.append(f'<text x="{self.left + 6 + 170 * j}" y="{ytop + 14}" fill="{colour}">'
                   f"{escape(label)}</text>")
        return out

    def footer(self, base: float, loop_start: int | None) -> list[str]:
        x, dx, n, top = self.x, self.dx, self.n, self.top
        out = []
        step = max(1, math.ceil(n / 20))
        for k in range(0, n, step):
            out.append(f'<text x="{_f(x(k) + dx / 2)}" y="{base + 14}" text-anchor="middle">'
                       f"{k}</text>")
        out.append(f'<text x="{self.left + self.plot_w / 2}" y="{base + 27}" '
                   f'text-anchor="middle" fill="#666666">tick</text>')
        if loop_start is not None and 0 <= loop_start < n:
            out.append(f'<line x1="{_f(x(loop_start))}" x2="{_f(x(loop_start))}" y1="{top}" '
                       f'y2="{base}" stroke="#d62728" stroke-width="1.5" '
                       f'stroke-dasharray="2 2"/>')
            out.append(f'<text x="{_f(x(loop_start) + 3)}" y="{top + 10}" fill="#d62728">'
                       "loop starts; repeats forever</text>")
        out.append("</svg>")
        return out


def reliability(confidence: Sequence[float], accuracy: Sequence[float],
                count: Sequence[int]) -> str:
    """A reliability diagram: accuracy against mean confidence per bin, and the diagonal."""
    size, pad = 300, 40
    n = len(count)
    w = (size - 2 * pad) / max(n, 1)
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}" '
        f'viewBox="0 0 {size} {size}" role="img" font-family="Helvetica, Arial, sans-serif" '
        f'font-size="10"><title>reliability diagram</title>',
        f'<rect x="0" y="0" width="{size}" height="{size}" fill="#ffffff"/>',
        f'<rect x="{pad}" y="{pad}" width="{size - 2 * pad}" height="{size - 2 * pad}" '
        'fill="none" stroke="#999999"/>',
        f'<line x1="{pad}" y1="{size - pad}" x2="{size - pad}" y2="{pad}" stroke="#555555" '
        'stroke-dasharray="4 3"/>',
    ]
    inner = size - 2 * pad
    for k in range(n):
        if count[k] == 0:
            continue
        h = accuracy[k] * inner
        out.append(f'<rect x="{_f(pad + k * w)}" y="{_f(size - pad - h)}" width="{_f(w)}" '
                   f'height="{_f(h)}" fill="#3182bd" stroke="#ffffff" stroke-width="0.5"/>')
        out.append(f'<circle cx="{_f(pad + confidence[k] * inner)}" '
                   f'cy="{_f(size - pad - accuracy[k] * inner)}" r="2.5" fill="#d62728"/>')
    out.append(f'<text x="{size / 2}" y="{size - 10}" text-anchor="middle">confidence (alpha)'
               "</text>")
    out.append(f'<text x="12" y="{size / 2}" text-anchor="middle" '
               f'transform="rotate(-90 12 {size / 2})">accuracy</text>')
    out.append(f'<text x="{pad}" y="{size - pad + 12}" text-anchor="middle">0</text>')
    out.append(f'<text x="{size - pad}" y="{size - pad + 12}" text-anchor="middle">1</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def confusion(matrix: Sequence[Sequence[int]], classes: Sequence[str]) -> str:
    """A confusion matrix (rows: true class, columns: predicted), row-normalised shading."""
    n = len(classes)
    cell, pad = 32, 48
    size = pad + n * cell + 10
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}" '
        f'viewBox="0 0 {size} {size}" role="img" font-family="Helvetica, Arial, sans-serif" '
        f'font-size="9"><title>confusion matrix</title>',
        f'<rect x="0" y="0" width="{size}" height="{size}" fill="#ffffff"/>',
    ]
    for i in range(n):
        total = sum(matrix[i]) or 1
        out.append(f'<text x="{pad - 4}" y="{pad + i * cell + cell / 2 + 3}" '
                   f'text-anchor="end">{escape(classes[i])}</text>')
        out.append(f'<text x="{pad + i * cell + cell / 2}" y="{pad - 6}" '
                   f'text-anchor="middle">{escape(classes[i])}</text>')
        for j in range(n):
            share = matrix[i][j] / total
            shade = round(255 - 200 * share)
            colour = f"#{shade:02x}{shade:02x}ff"
            out.append(f'<rect x="{pad + j * cell}" y="{pad + i * cell}" width="{cell}" '
                       f'height="{cell}" fill="{colour}" stroke="#ffffff"/>')
            if matrix[i][j]:
                out.append(f'<text x="{pad + j * cell + cell / 2}" '
                           f'y="{pad + i * cell + cell / 2 + 3}" text-anchor="middle">'
                           f"{matrix[i][j]}</text>")
    out.append(f'<text x="8" y="{pad + n * cell / 2}" text-anchor="middle" '
               f'transform="rotate(-90 8 {pad + n * cell / 2})">true</text>')
    out.append(f'<text x="{pad + n * cell / 2}" y="12" text-anchor="middle">predicted</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def front(settings: Sequence[Mapping[str, Any]], *, x_key: str, y_key: str, scale_x: float,
          front_points: Sequence[Mapping[str, Any]], recommended: Mapping[str, Any] | None,
          spec_setting: int | None, bound: float | None) -> str:
    """The risk/efficiency trade-off: ``y_key`` (a misread-motion probability) against
    ``x_key`` (expected task ticks, times ``scale_x`` for seconds) at every setting; the Pareto
    front joined, the recommendation ringed, the spec's own setting a star, the bound dashed."""
    width, height, pad = 420, 300, 48
    pts = [(float(s["risks"][x_key]) * scale_x, float(s["risks"][y_key])) for s in settings
           if x_key in s["risks"] and y_key in s["risks"]]
    xs = [p[0] for p in pts] or [0.0, 1.0]
    ys = [p[1] for p in pts] + ([bound] if bound is not None else [])
    x0, x1 = min(xs), max(xs)
    y0, y1 = 0.0, max([*ys, 1e-9])
    margin = 0.5 if x0 == x1 else 0.05 * (x1 - x0)
    x0, x1 = x0 - margin, x1 + margin
    y1 *= 1.1

    def sx(v: float) -> str:
        return _f(pad + (v - x0) / (x1 - x0) * (width - 2 * pad))

    def sy(v: float) -> str:
        return _f(height - pad - (v - y0) / (y1 - y0) * (height - 2 * pad))

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'viewBox="0 0 {width} {height}" role="img" font-family="Helvetica, Arial, sans-serif" '
        f'font-size="10"><title>risk against task time</title>',
        f'<rect x="0" y="0" width="{width}" height="{height}" fill="#ffffff"/>',
        f'<rect x="{pad}" y="{pad}" width="{width - 2 * pad}" height="{height - 2 * pad}" '
        'fill="none" stroke="#999999"/>',
    ]
    if bound is not None:
        out.append(f'<line x1="{pad}" y1="{sy(bound)}" x2="{width - pad}" y2="{sy(bound)}" '
                   'stroke="#d62728" stroke-dasharray="4 3"/>')
        out.append(f'<text x="{width - pad - 2}" y="{_f(float(sy(bound)) - 3)}" '
                   f'text-anchor="end" fill="#d62728">bound {bound:g}</text>')
    line = sorted((float(s["risks"][x_key]) * scale_x, float(s["risks"][y_key]))
                  for s in front_points if x_key in s["risks"] and y_key in s["risks"])
    if len(line) > 1:
        out.append('<polyline fill="none" stroke="#000000" stroke-width="1" points="'
                   + " ".join(f"{sx(a)},{sy(b)}" for a, b in line) + '"/>')
    for a, b in pts:
        out.append(f'<circle cx="{sx(a)}" cy="{sy(b)}" r="2.5" fill="#3182bd"/>')
    if recommended is not None and x_key in recommended["risks"]:
        a, b = float(recommended["risks"][x_key]) * scale_x, float(recommended["risks"][y_key])
        out.append(f'<circle cx="{sx(a)}" cy="{sy(b)}" r="6" fill="none" stroke="#d62728" '
                   'stroke-width="1.5"><title>recommended</title></circle>')
    if spec_setting is not None and spec_setting < len(pts):
        a, b = pts[spec_setting]
        out.append(f'<text x="{sx(a)}" y="{_f(float(sy(b)) + 4)}" text-anchor="middle" '
                   'font-size="14" fill="#1f77b4">★<title>the spec\'s own values</title></text>')
    out.append(f'<text x="{width / 2}" y="{height - 12}" text-anchor="middle">expected task '
               "time (s)</text>")
    out.append(f'<text x="12" y="{height / 2}" text-anchor="middle" '
               f'transform="rotate(-90 12 {height / 2})">P({escape(y_key)})</text>')
    for v, anchor in ((x0, "start"), (x1, "end")):
        out.append(f'<text x="{sx(v)}" y="{height - pad + 12}" text-anchor="{anchor}">'
                   f"{v:.4g}</text>")
    out.append(f'<text x="{pad - 3}" y="{sy(y1)}" text-anchor="end">{y1:.3g}</text>')
    out.append(f'<text x="{pad - 3}" y="{sy(0.0)}" text-anchor="end">0</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"
