"""The report's Thresholds section: where the spec's own parameter values sit in each result's
verdict regions (``taskvet tune``), how far they are from the nearest boundary, and the
risk/efficiency trade-off.

The regions come from a recorded ``taskvet tune --json`` file, or are computed in the report
over a box the user gives (``NAME=LO:HI`` items; the full box of the constraints is too slow
for a report). Either way the section says what it was computed from. A distance is measured
along one parameter, the others at the spec's values: to the nearest value where the result's
status changes, in the unit of what the parameter is compared with (alpha for a threshold,
seconds for a duration). Where no status change lies inside the box, the distance is null and
the box's end says how far it was looked.
"""

from __future__ import annotations

import hashlib
import itertools
from collections.abc import Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

from automaton import Spec
from automaton.analysis import from_ordinal, ordinal
from verify.report._probrisk import EvidenceFileError, field, read_json
from verify.tune.axes import Bound, Edge, decimal
from verify.tune.regions import Region

NOT_ASKED = ("not computed: give a recorded tuning (--tune FILE, from taskvet tune SPEC --json "
             "FILE) or a box to compute it over (--tune-param NAME=LO:HI, repeatable)")
_STATUSES = ("holds", "fails", "vacuous")


def _fraction(text: Any, where: str, file: str) -> Fraction:
    try:
        return Fraction(str(text))
    except (ValueError, ZeroDivisionError):
        raise EvidenceFileError(f"taskvet: error: {file}: {where}: expected an exact number "
                                f"as a string (\"0.125\", \"1/3\"), got {text!r}") from None


class _Reader:
    """A tuning JSON read back into regions, every field checked (file and field named)."""

    def __init__(self, data: Mapping[str, Any], file: str, spec: Spec) -> None:
        self.data, self.file, self.spec = data, file, spec
        raw_box = field(data, "box", file, dict, "the box, {NAME: {lo, hi}}")
        if not raw_box:
            raise EvidenceFileError(f"taskvet: error: {file}: $.box: no parameter")
        self.box: dict[str, tuple[Fraction, Fraction]] = {}
        for name in raw_box:
            if name not in spec.parameters:
                raise EvidenceFileError(f"taskvet: error: {file}: $.box.{name}: {spec.file} "
                                        f"has no parameter {name!r}")
            lo = _fraction(field(data, f"box.{name}.lo", file, str, "a number as a string"),
                           f"$.box.{name}.lo", file)
            hi = _fraction(field(data, f"box.{name}.hi", file, str, "a number as a string"),
                           f"$.box.{name}.hi", file)
            self.box[name] = (lo, hi)

    def bound(self, raw: Mapping[str, Any], name: str, end: str, where: str) -> Bound:
        ref = raw.get(end)
        closed = raw.get(f"{end}_closed")
        doubles = raw.get(f"{end}_doubles")
        if not isinstance(ref, str) or not isinstance(closed, bool):
            raise EvidenceFileError(f"taskvet: error: {self.file}: {where}: expected '{end}' "
                                    f"(a string) and '{end}_closed' (true or false)")
        if doubles is not None and (not isinstance(doubles, int) or isinstance(doubles, bool)):
            raise EvidenceFileError(f"taskvet: error: {self.file}: {where}.{end}_doubles: "
                                    f"expected an integer, got {doubles!r}")
        if ref not in self.box:
            value = _fraction(ref, f"{where}.{end}", self.file)
            box_end = self.box[name][0 if end == "lo" else 1]
            if doubles is None and closed and value == box_end:
                return Bound(None, value)
        if doubles is not None:
            return Bound(Edge(ref, doubles), Fraction(0))
        below = (not closed) if end == "lo" else closed
        return Bound(Edge(ref, None, below), Fraction(0))

    def results(self) -> list[tuple[str, str, list[Region]]]:
        out = []
        raw_results = field(self.data, "results", self.file, list, "the list of results")
        for k in range(len(raw_results)):
            at = f"results.{k}"
            name = field(self.data, f"{at}.name", self.file, str, "the result's name")
            kind = field(self.data, f"{at}.kind", self.file, str, "the result's kind")
            regions = []
            raw_regions = field(self.data, f"{at}.regions", self.file, list, "a list")
            for j in range(len(raw_regions)):
                here = f"{at}.regions.{j}"
                status = field(self.data, f"{here}.status", self.file, str, "a status")
                if status not in _STATUSES:
                    raise EvidenceFileError(f"taskvet: error: {self.file}: $.results[{k}]."
                                        f"regions[{j}].status: expected holds, fails or "
                                        f"vacuous, got {status!r}")
                box = {}
                for p in self.box:
                    raw_b = field(self.data, f"{here}.box.{p}", self.file, dict,
                                  "{lo, hi, lo_closed, hi_closed}")
                    where = f"$.results[{k}].regions[{j}].box.{p}"
                    box[p] = (self.bound(raw_b, p, "lo", where),
                              self.bound(raw_b, p, "hi", where))
                regions.append(Region(status, box, {}))
            out.append((name, kind, regions))
        return out


def _status_at(regions: Sequence[Region], point: Mapping[str, Fraction], name: str,
               file: str) -> tuple[str, Region]:
    found = [r for r in regions if r.contains(point)]
    if len(found) != 1:
        where = ", ".join(f"{p}={decimal(v)}" for p, v in point.items())
        raise EvidenceFileError(f"taskvet: error: {file}: {name}: {len(found)} regions "
                                f"contain {where}; a result's regions must partition the box")
    return found[0].status, found[0]


def _start_of_double(o: int) -> Fraction:
    """Where the values whose nearest double is the ``o``-th begin."""
    return (Fraction(from_ordinal(o)) + Fraction(from_ordinal(o - 1))) / 2


def _candidates(regions: Sequence[Region], p: str, point: Mapping[str, Fraction]
                ) -> set[Fraction]:
    """Every value of ``p`` (the others at ``point``) where a region's bound may be crossed."""
    out: set[Fraction] = set()
    for r in regions:
        for q, bounds in r.box.items():
            for b in bounds:
                e = b.edge
                if e is None:
                    continue
                if q == p:
                    out.add(e.position(point)[0])
                elif e.ref == p:
                    if e.doubles is None:
                        out.add(point[q])
                    else:
                        o = ordinal(float(point[q])) - e.doubles
                        out |= {_start_of_double(o), _start_of_double(o + 1)}
    return out


def distances(regions: Sequence[Region], point: Mapping[str, Fraction],
              box: Mapping[str, tuple[Fraction, Fraction]], name: str, file: str
              ) -> dict[str, dict[str, float | None]]:
    """Per parameter: how far below and above ``point`` the status first changes (None:
    nowhere inside the box), and how far the box reaches each way."""
    here, _ = _status_at(regions, point, name, file)
    out = {}
    for p, (lo, hi) in box.items():
        v = point[p]
        found: dict[str, float | None] = {"below": None, "above": None,
                                          "box_below": float(v - lo), "box_above": float(hi - v)}
        cands = sorted(c for c in _candidates(regions, p, point) if lo <= c <= hi)
        up = [c for c in cands if c >= v] + [hi]
        for c, nxt in itertools.pairwise(up):
            beyond = (c + nxt) / 2 if nxt > c else c
            if any(_status_at(regions, {**point, p: x}, name, file)[0] != here
                   for x in (c, beyond)):
                found["above"] = float(c - v)
                break
        down = [c for c in reversed(cands) if c <= v] + [lo]
        for c, nxt in itertools.pairwise(down):
            beyond = (c + nxt) / 2 if nxt < c else c
            if any(_status_at(regions, {**point, p: x}, name, file)[0] != here
                   for x in (c, beyond)):
                found["below"] = float(v - c)
                break
        out[p] = found
    return out


def _units(spec: Spec, box: Mapping[str, tuple[Fraction, Fraction]]) -> dict[str, str]:
    from verify.tune.relations import relations

    rel = relations(spec, box)
    units = {p: "" for p in box}
    for input_name, params in rel.real.items():
        for p in params:
            units[p] = input_name
    for _timer, _op, p in rel.timers:
        if p in units:
            units[p] = "s"
    return units


def _region_text(region: Region) -> str:
    parts = []
    for p, (lo, hi) in region.box.items():
        left = "[" if lo.to_json(True)["lo_closed"] else "("
        right = "]" if hi.to_json(False)["hi_closed"] else ")"
        parts.append(f"{p} ∈ {left}{lo.text()}, {hi.text()}{right}")
    return ", ".join(parts)


def _nearest(dist: Mapping[str, Mapping[str, float | None]], units: Mapping[str, str]
             ) -> dict[str, Any] | None:
    best: dict[str, Any] | None = None
    for p, d in dist.items():
        for side in ("below", "above"):
            v = d[side]
            if v is not None and (best is None or v < best["distance"]):
                best = {"parameter": p, "direction": side, "distance": v, "unit": units[p]}
    return best


def thresholds_section(
    spec: Spec,
    *,
    recorded: str | Path | None,
    box_items: Sequence[str],
    error_model: str | Path | None,
) -> dict[str, Any]:
    """The section as report data (``status`` "run" or "not run" with the reason)."""
    if recorded is not None:
        file = str(recorded)
        data = read_json(file, "--tune")
        source = {"kind": "recorded", "file": file,
                  "sha256": hashlib.sha256(Path(file).read_bytes()).hexdigest(),
                  "how": f"a recorded taskvet tune --json file, {file}"}
        sha = field(data, "sha256", file, str, "the spec's sha256, a string")
        if sha != spec.sha256:
            raise EvidenceFileError(
                f"taskvet: error: {file}: $.sha256: the tuning is of a spec with sha256 "
                f"{sha[:12]}..., not {spec.file} ({spec.sha256[:12]}...); run taskvet tune "
                f"{spec.file} --json FILE again")
    elif box_items:
        data, source = _compute(spec, box_items, error_model)
        file = "the report's own tuning"
    else:
        return {"status": "not run", "reason": NOT_ASKED}
    return _section(spec, data, file, source)


def _compute(spec: Spec, box_items: Sequence[str], error_model: str | Path | None
             ) -> tuple[dict[str, Any], dict[str, Any]]:
    from verify.tune.box import box_from
    from verify.tune.regions import tune_regions

    box = box_from(spec, box_items)
    data = tune_regions(spec, box).to_json()
    how = "computed in the report over " + ", ".join(f"{p}={decimal(lo)}:{decimal(hi)}"
                                                     for p, (lo, hi) in box.items())
    if error_model is not None:
        from verify.risk import load_error_model
        from verify.tune.tradeoff import trade_off

        data["tradeoff"] = trade_off(spec, box, load_error_model(str(error_model)),
                                     per_axis=5).to_json()
        how += f"; the trade-off on the grid the error model {error_model} makes exact"
    return data, {"kind": "computed", "file": None, "sha256": None, "how": how}


def _section(spec: Spec, data: Mapping[str, Any], file: str, source: dict[str, Any]
             ) -> dict[str, Any]:
    reader = _Reader(data, file, spec)
    box = reader.box
    fixed = data.get("fixed", {})
    if isinstance(fixed, Mapping):
        for p, text in fixed.items():
            if p in spec.parameters and str(text) != decimal(spec.parameters[p].value):
                raise EvidenceFileError(
                    f"taskvet: error: {file}: $.fixed.{p}: the tuning held {p} at {text}, the "
                    f"report's spec has {decimal(spec.parameters[p].value)} (--set?)")
    point = {p: spec.parameters[p].value for p in box}
    for p, (lo, hi) in box.items():
        if not lo <= point[p] <= hi:
            raise EvidenceFileError(
                f"taskvet: error: {file}: $.box.{p}: the spec's {p} = {decimal(point[p])} lies "
                f"outside the tuned [{decimal(lo)}, {decimal(hi)}]; tune over a box that "
                "holds it")
    units = _units(spec, box)
    results = []
    for k, (name, kind, regions) in enumerate(reader.results()):
        where = f"$.results[{k}].regions"
        status, region = _status_at(regions, point, where, file)
        dist = distances(regions, point, box, where, file)
        results.append({"name": name, "kind": kind, "status": status,
                        "region": _region_text(region), "distances": dist,
                        "nearest": _nearest(dist, units)})
    cells = data.get("cells")
    return {
        "status": "run",
        "source": source,
        "box": {p: {"lo": decimal(lo), "hi": decimal(hi)} for p, (lo, hi) in box.items()},
        "cells": cells if isinstance(cells, int) and not isinstance(cells, bool) else None,
        "parameters": {p: {"value": decimal(point[p]), "unit": units[p]} for p in box},
        "results": results,
        "tradeoff": _tradeoff(data.get("tradeoff"), file, spec),
    }


def _tradeoff(raw: Any, file: str, spec: Spec) -> dict[str, Any] | None:
    """The recorded trade-off's front and recommendation, as the plot needs them."""
    if raw is None:
        return None
    if not isinstance(raw, Mapping):
        raise EvidenceFileError(f"taskvet: error: {file}: $.tradeoff: expected an object")
    wrap = {"tradeoff": raw}
    objectives = field(wrap, "tradeoff.objectives", file, dict, "{misread, time, ui}")
    settings = field(wrap, "tradeoff.settings", file, list, "the list of settings")
    front = field(wrap, "tradeoff.front", file, list, "the list of front settings")
    rec = raw.get("recommended")
    bounds = raw.get("bounds", {})
    if not isinstance(bounds, Mapping) or not all(isinstance(v, str) for v in bounds.values()):
        raise EvidenceFileError(f"taskvet: error: {file}: $.tradeoff.bounds: expected "
                                "{risk: \"<= 0.05\"}")

    def point(s: Any, where: str) -> dict[str, Any]:
        params = field({"s": s}, "s.parameters", file, dict, "{NAME: value}")
        risks = field({"s": s}, "s.risks", file, dict, "{risk: value}")
        values = {k: float(v) for k, v in risks.items()
                  if isinstance(v, int | float) and not isinstance(v, bool)}
        if set(values) != set(risks):
            raise EvidenceFileError(f"taskvet: error: {file}: {where}.risks: every value must "
                                    "be a number")
        return {"parameters": {k: str(v) for k, v in params.items()}, "risks": values}

    out_settings = [point(s, f"$.tradeoff.settings[{k}]") for k, s in enumerate(settings)]
    own = {p: decimal(v.value) for p, v in spec.parameters.items()}
    return {
        "objectives": {k: str(v) for k, v in objectives.items()},
        "bounds": dict(bounds),
        "period": float(spec.period),
        "settings": out_settings,
        "front": [point(s, f"$.tradeoff.front[{k}]") for k, s in enumerate(front)],
        "recommended": None if rec is None else point(rec, "$.tradeoff.recommended"),
        "spec_setting": next((k for k, s in enumerate(out_settings)
                              if all(own.get(p) == v for p, v in s["parameters"].items())),
                             None),
    }
