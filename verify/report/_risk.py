"""The report's ISO 14971 and IEC 62304 parts: per-hazard risk evaluation, the risk-management
summary, and the sign-off blocks.

A hazard's probability level comes from the spec's risks computed with an error model
(``taskvet risk``, the report's Risk section): the largest probability per task of a risk with
an upper bound whose requirement mitigates the hazard, placed in a level by the matrix's
``per_task`` bounds. A level given from outside (``--probability``) takes precedence. Without
either it is "not estimated", and no risk level, acceptability or residual risk is claimed.
A risk-control measure is a requirement that mitigates the hazard; it is verified when it has
at least one property and every one of them holds.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from automaton import Spec
from automaton.errors import TaskvetError

NOT_ESTIMATED = "not estimated"
SIGN_OFF_ROLES = (("prepared_by", "prepared by"), ("reviewed_by", "reviewed by"),
                  ("approved_by", "approved by"))


class RiskInputError(TaskvetError, ValueError):
    """A probability or a sign-off block the report was given does not fit; says which."""


def _controls(spec: Spec, hazard: str, verdicts: Mapping[str, str]) -> list[dict[str, Any]]:
    out = []
    for rid, req in spec.requirements.items():
        if hazard not in req.hazards:
            continue
        props = [name for name, p in verdicts.items() if p == rid]
        out.append({"requirement": rid, "type": req.control, "properties": props})
    return out


def _harm_probabilities(risks: Mapping[str, Any]) -> dict[str, tuple[float, str]]:
    """Hazard id -> (the largest computed probability per task of a risk bounded from above
    that traces to it, that risk's name): only those risks bound how often harm may occur."""
    out: dict[str, tuple[float, str]] = {}
    if risks.get("status") != "run":
        return out
    for r in risks["results"]:
        if r["kind"] != "probability" or r["value"] is None or not r["bound"].startswith("<"):
            continue
        for h in r["hazards"]:
            if h not in out or r["value"] > out[h][0]:
                out[h] = (r["value"], r["name"])
    return out


def _estimated(
    spec: Spec, risks: Mapping[str, Any]
) -> tuple[dict[str, tuple[str, str]], str]:
    """(hazard id -> (probability level, where it comes from), why a hazard has none)."""
    matrix = spec.risk
    if risks.get("status") != "run":
        return {}, f"no risk was computed ({risks.get('reason') or 'no error model'})"
    if matrix is None or not matrix.per_task:
        return {}, "the risk matrix declares no per_task bounds for its levels"
    model = risks["error_model"]["path"]
    out = {}
    for h, (value, name) in _harm_probabilities(risks).items():
        level = matrix.level_of(value)
        if level is not None:
            out[h] = (level, f"taskvet risk: P({name}) = {value:.3g} per task, error model "
                             f"{model}")
    return out, "no risk of the spec with an upper bound traces to it"


def assess_hazards(
    spec: Spec,
    hazards: list[dict[str, Any]],
    properties: list[dict[str, Any]],
    *,
    probabilities: Mapping[str, str],
    source: str,
    risks: Mapping[str, Any],
) -> None:
    """Add the ISO 14971 fields to each hazard entry of the report (in place): levels given in
    ``probabilities`` (from ``source``), else from the computed ``risks`` section."""
    unknown = sorted(set(probabilities) - set(spec.hazards))
    if unknown:
        raise RiskInputError(f"taskvet: error: probability given for unknown hazard(s) "
                             f"{', '.join(unknown)} (hazards: {', '.join(spec.hazards)})")
    matrix = spec.risk
    if probabilities and matrix is None:
        raise RiskInputError("taskvet: error: probabilities were given but the spec declares "
                             "no risk matrix (add 'risk:' to the spec)")
    requirement_of = {p["name"]: p["requirement"] for p in properties}
    verdict_of = {p["name"]: p["verdict"] for p in properties}
    estimated, why_not = _estimated(spec, risks)
    given = {h: (level, source or "taskvet risk") for h, level in probabilities.items()}
    for h in hazards:
        controls = _controls(spec, h["id"], requirement_of)
        for c in controls:
            c["verified"] = bool(c["properties"]) and all(
                verdict_of[n] == "holds" for n in c["properties"])
        h["controls"] = controls
        probability, origin = given.get(h["id"]) or estimated.get(h["id"]) or (None, None)
        if probability is not None and matrix is not None:
            if probability not in matrix.probabilities:
                raise RiskInputError(
                    f"taskvet: error: hazard {h['id']}: probability {probability!r} is not a "
                    f"level of the spec's risk matrix ({', '.join(matrix.probabilities)})")
            level: str | None = matrix.level(h["severity"], probability)
        else:
            level = None
        h["probability"] = probability or NOT_ESTIMATED
        h["probability_source"] = origin
        h["risk_level"] = level
        h["acceptable"] = None if level is None or matrix is None else matrix.is_acceptable(level)
        why = why_not if matrix is not None else "no risk matrix in the spec"
        h["residual_risk"] = _residual(h, controls, level, why)


def _residual(
    h: Mapping[str, Any], controls: list[dict[str, Any]], level: str | None, why: str
) -> str:
    unverified = [c["requirement"] for c in controls if not c["verified"]]
    if not controls:
        return "not controlled: no requirement mitigates this hazard"
    if unverified:
        return f"cannot be claimed: control {', '.join(unverified)} not verified"
    if level is None:
        return f"not estimated: {why}"
    return f"{level} ({'acceptable' if h['acceptable'] else 'not acceptable'})"


def risk_summary(spec: Spec, hazards: list[dict[str, Any]]) -> dict[str, Any]:
    """The risk-management summary: the matrix, and how many hazards are where."""
    m = spec.risk
    counts = {
        "hazards": len(hazards),
        "estimated": sum(1 for h in hazards if h["risk_level"] is not None),
        "acceptable": sum(1 for h in hazards if h["acceptable"] is True),
        "not_acceptable": sum(1 for h in hazards if h["acceptable"] is False),
        "not_estimated": sum(1 for h in hazards if h["probability"] == NOT_ESTIMATED),
        "controls_verified": sum(1 for h in hazards
                                 if h["controls"] and all(c["verified"] for c in h["controls"])),
    }
    if not hazards:
        statement = "The spec lists no hazard: there is no risk to evaluate, and no evidence."
    elif counts["estimated"] < len(hazards):
        statement = (f"{counts['not_estimated']} of {len(hazards)} hazards have no probability "
                     "estimate: their risk is not evaluated and no overall residual risk is "
                     "claimed.")
    elif counts["not_acceptable"]:
        statement = f"{counts['not_acceptable']} hazards carry a risk that is not acceptable."
    else:
        statement = "Every hazard's estimated risk is acceptable."
    return {
        "matrix": None if m is None else {
            "probabilities": list(m.probabilities),
            "levels": {k: list(v) for k, v in m.levels.items()},
            "acceptable": list(m.acceptable),
            "per_task": list(m.per_task) or None,
        },
        "summary": counts,
        "statement": statement,
    }


def sign_off_blocks(given: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Prepared by / reviewed by / approved by, each ``{name, role, date}`` or blanks."""
    known = [k for k, _ in SIGN_OFF_ROLES]
    extra = sorted(set(given) - set(known))
    if extra:
        raise RiskInputError(f"taskvet: error: sign-off: unknown block(s) {', '.join(extra)} "
                             f"(blocks: {', '.join(known)})")
    out = []
    for key, title in SIGN_OFF_ROLES:
        block = given.get(key) or {}
        if not isinstance(block, Mapping):
            raise RiskInputError(f"taskvet: error: sign-off: {key} must be a mapping of name, "
                                 "role and date")
        bad = sorted(set(block) - {"name", "role", "date"})
        if bad:
            raise RiskInputError(f"taskvet: error: sign-off: {key} has unknown key(s) "
                                 f"{', '.join(bad)} (keys: name, role, date)")
        out.append({"block": title,
                    **{k: (str(block[k]) if block.get(k) is not None else None)
                       for k in ("name", "role", "date")}})
    return out
