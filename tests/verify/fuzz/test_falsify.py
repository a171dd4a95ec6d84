"""Robustness-guided falsification beats random search on a bug at a threshold."""

from __future__ import annotations

from automaton import loads
from tests.paths import ROOT, SPEC
from verify.fuzz.falsify import falsify, random_search
from verify.fuzz.monitor import monitor_trace


def seeded_bug() -> str:
    text = (ROOT / SPEC).read_text()
    return text.replace("    when: alpha <= T_l\n", "    when: alpha < T_l - 1e-7\n", 1)


def test_guided_search_finds_a_threshold_bug_that_random_search_misses() -> None:
    spec = loads(seeded_bug(), "seeded_bug.yaml")
    guided = falsify(spec, budget=3000, seed=0)
    assert guided.found and guided.traces < 500
    assert "low_confidence_stops" in guided.properties
    run = monitor_trace(spec, list(guided.samples))
    assert "low_confidence_stops" in {v.property for v in run.violations}
    plain = random_search(spec, budget=50_000, seed=0)
    assert not plain.found and plain.traces == 50_000


def test_same_seed_same_search() -> None:
    spec = loads(seeded_bug(), "seeded_bug.yaml")
    a, b = falsify(spec, budget=400, seed=3), falsify(spec, budget=400, seed=3)
    assert (a.found, a.traces, a.samples, a.robustness) == (
        b.found,
        b.traces,
        b.samples,
        b.robustness,
    )


def test_a_correct_spec_is_not_falsified() -> None:
    from automaton import load

    r = falsify(load(SPEC), budget=600, seed=1)
    assert not r.found and r.traces == 600
    assert all(x >= 0 for x in r.robustness)
