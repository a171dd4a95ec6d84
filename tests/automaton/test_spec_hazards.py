"""Hazards and requirements: typed values, every problem located at file, line and column."""

from __future__ import annotations

import dataclasses

import pytest

from automaton import SpecError, load, load_text
from automaton.model import SEVERITIES, Hazard, Requirement
from tests.paths import SPEC

BASE = SPEC.read_text()
_TAIL = BASE[BASE.index("hazards:\n") :]
HEAD = BASE[: BASE.index("hazards:\n")]


def problems(text: str) -> list[str]:
    with pytest.raises(SpecError) as info:
        load_text(text, "h.yaml")
    return [str(p) for p in info.value.problems]


def located(msgs: list[str], text: str, needle: str, line_text: str) -> str:
    """The one message containing ``needle``; it must point at ``line_text``'s line."""
    found = [m for m in msgs if needle in m]
    assert len(found) == 1, (needle, msgs)
    line = text.splitlines().index(line_text) + 1
    file, got, col, _ = found[0].split(":", 3)
    assert (file, int(got)) == ("h.yaml", line), found[0]
    assert int(col) >= 1
    return found[0]


def test_bundled_spec_has_typed_hazards_and_requirements() -> None:
    spec = load(SPEC)
    assert len(spec.hazards) >= 5 and len(spec.requirements) >= 5
    assert all(isinstance(h, Hazard) for h in spec.hazards.values())
    assert all(isinstance(r, Requirement) for r in spec.requirements.values())
    assert {h.severity for h in spec.hazards.values()} <= set(SEVERITIES)
    for r in spec.requirements.values():
        assert r.hazards and set(r.hazards) <= set(spec.hazards)
    h = spec.hazards["H4"]
    assert "perception has failed" in h.description and h.severity == "critical"
    with pytest.raises(dataclasses.FrozenInstanceError):
        h.severity = "minor"  # type: ignore[misc]
    with pytest.raises(TypeError):
        spec.hazards["H0"] = h  # type: ignore[index]


def test_every_property_of_the_bundled_spec_traces_to_a_requirement() -> None:
    from verify.logic.properties import parse_properties

    spec = load(SPEC)
    props = parse_properties(spec)
    traced = {p.name: p.requirement for p in props}
    assert traced["low_confidence_stops"] == "SR1"
    missing = [n for n, r in traced.items() if r is None]
    assert missing == ["end_reachable"]  # a sanity witness, not a safety property


def test_hazard_problems_are_located() -> None:
    text = HEAD + (
        "hazards:\n"
        "  H1: {description: collision, harm: injury, severity: serius}\n"
        "  H2: {description: x, harm: y, severity: minor, likelihood: 3}\n"
        "  H3: {description: 3}\n"
        "  H4: [a]\n"
        "  H5: {description: x, harm: y, severity: 4}\n"
        "requirements: {}\n"
    )
    msgs = problems(text)
    m = located(msgs, text, "H1 severity must be one of", "  H1: {description: collision, harm: "
                "injury, severity: serius}")
    assert "did you mean 'serious'?" in m and m.endswith("@ $.hazards.H1.severity")
    assert int(m.split(":")[2]) == text.splitlines()[int(m.split(":")[1]) - 1].index("serius") + 1
    m = located(msgs, text, "unknown key 'likelihood'", "  H2: {description: x, harm: y, "
                "severity: minor, likelihood: 3}")
    assert m.endswith("@ $.hazards.H2.likelihood")
    located(msgs, text, "hazard H3 needs 'harm:'", "  H3: {description: 3}")
    located(msgs, text, "hazard H3 needs 'severity:'", "  H3: {description: 3}")
    located(msgs, text, "hazard H3 description must be a string", "  H3: {description: 3}")
    located(msgs, text, "hazard H4 must be a mapping, got a list", "  H4: [a]")
    m = located(msgs, text, "hazard H5 severity", "  H5: {description: x, harm: y, severity: 4}")
    assert "got 4" in m
    for level in SEVERITIES:
        assert level in m


def test_requirement_problems_are_located() -> None:
    text = HEAD + (
        "hazards:\n"
        "  H1: {description: collision, harm: injury, severity: serious}\n"
        "requirements:\n"
        "  R1: {text: keep away, hazards: [H1, H2]}\n"
        '  R2: {text: "", hazards: []}\n'
        "  R3: {hazards: H1}\n"
        "  R4: {text: ok, hazards: [H1, H1, 3], owner: me}\n"
        "  R5: {text: ok}\n"
        "  R6: not a mapping\n"
    )
    msgs = problems(text)
    m = located(msgs, text, "names unknown hazard 'H2'", "  R1: {text: keep away, hazards: "
                "[H1, H2]}")
    assert m.endswith("(hazards: H1) @ $.requirements.R1.hazards[1]")
    line = text.splitlines()[int(m.split(":")[1]) - 1]
    assert int(m.split(":")[2]) == line.index("H2") + 1
    located(msgs, text, "requirement R2 text must not be empty", '  R2: {text: "", hazards: []}')
    located(msgs, text, "R2 must name at least one hazard", '  R2: {text: "", hazards: []}')
    located(msgs, text, "requirement R3 needs 'text:'", "  R3: {hazards: H1}")
    located(msgs, text, "R3 hazards must be a list", "  R3: {hazards: H1}")
    r4 = "  R4: {text: ok, hazards: [H1, H1, 3], owner: me}"
    located(msgs, text, "names hazard 'H1' twice", r4)
    located(msgs, text, "a hazard is named by a string, got 3", r4)
    located(msgs, text, "unknown key 'owner' in requirement R4", r4)
    located(msgs, text, "requirement R5 needs 'hazards:", "  R5: {text: ok}")
    located(msgs, text, "requirement R6 must be a mapping", "  R6: not a mapping")


def test_requirement_may_name_a_hazard_with_its_own_problem_without_a_second_error() -> None:
    text = HEAD + (
        "hazards:\n  H1: {description: d, harm: h, severity: bad}\n"
        "requirements:\n  R1: {text: t, hazards: [H1]}\n"
    )
    msgs = problems(text)
    assert len(msgs) == 1 and "severity" in msgs[0]


def test_property_naming_an_unknown_requirement_is_located() -> None:
    from verify.logic.properties import parse_properties

    text = BASE.replace("    requirement: SR6\n", "    requirement: SR66\n")
    assert text != BASE
    spec = load_text(text, "h.yaml")
    with pytest.raises(SpecError) as info:
        parse_properties(spec)
    (msg,) = [str(p) for p in info.value.problems]
    assert "unknown requirement 'SR66'" in msg and msg.startswith("h.yaml:")
    assert int(msg.split(":")[1]) == text.splitlines().index("    requirement: SR66") + 1


def test_the_bundled_tail_is_what_the_loader_reads() -> None:
    # the analysis in the bundled spec is read as written: every hazard and requirement key
    spec = load(SPEC)
    for key in spec.hazards:
        assert f"\n  {key}:\n" in _TAIL
    for key, r in spec.requirements.items():
        assert f"\n  {key}:\n" in _TAIL
        assert spec.source.node(f"$.requirements.{key}.hazards") is not None
        assert r.text == spec.source.node(f"$.requirements.{key}.text").value  # type: ignore[union-attr]
