"""The report's ISO 14971 and IEC 62304 parts: per-hazard risk evaluation, the risk-management
summary, and the sign-off blocks.

A hazard's probability is an input (from an error model: ``taskvet risk``); without one it is
"not estimated", and no risk level, acceptability or residual risk is claimed. A risk-control
measure is a requirement that mitigates the hazard; it is verified when it has at least one
property and every one of them holds.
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


def assess_hazards(
    spec: Spec,
    hazards: list[dict[str, Any]],
    properties: list[dict[str, Any]],
    *,
    probabilities: Mapping[str, str],
    source: str,
) -> None:
    """Add the ISO 14971 fields to each hazard entry of the report (in place)."""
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
    for h in hazards:
        controls = _controls(spec, h["id"], requirement_of)
        for c in controls:
            c["verified"] = bool(c["properties"]) and all(
                verdict_of[n] == "holds" for n in c["properties"])
        h["controls"] = controls
        probability = probabilities.get(h["id"])
        if probability is not None and matrix is not None:
            if probability not in matrix.probabilities:
                raise RiskInputError(
                    f"taskvet: error: hazard {h['id']}: probability {probability!r} is not a "
                    f"level of the spec's risk matrix ({', '.join(matrix.probabilities)})")
            level: str | None = matrix.level(h["severity"], probability)
        else:
            level = None
        h["probability"] = probability or NOT_ESTIMATED
        h["probability_source"] = (source or "taskvet risk") if probability else None
        h["risk_level"] = level
        h["acceptable"] = None if level is None or matrix is None else matrix.is_acceptable(level)
        h["residual_risk"] = _residual(h, controls, level, matrix is not None)


def _residual(
    h: Mapping[str, Any], controls: list[dict[str, Any]], level: str | None, has_matrix: bool
) -> str:
    unverified = [c["requirement"] for c in controls if not c["verified"]]
    if not controls:
        return "not controlled: no requirement mitigates this hazard"
    if unverified:
        return f"cannot be claimed: control {', '.join(unverified)} not verified"
    if level is None:
        why = "no error model" if has_matrix else "no risk matrix in the spec"
        return f"not estimated ({why}; run taskvet risk)"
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
