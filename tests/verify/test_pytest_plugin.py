"""The pytest plugin: ``pytest --taskvet SPECS`` runs each property as a test."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

# pytester's in-process runs drop the modules they imported afterwards; numpy cannot be
# imported twice in one process, so what the plugin imports is imported here, once.
import verify.check
import verify.fuzz

pytest_plugins = ["pytester"]
_KEEP = (verify.check, verify.fuzz)

LAMP = """\
taskvet: 1
name: lamp
period: 0.1
parameters: {LOW: 0.2}
inputs:
  level: {type: real, min: 0, max: 1}
outputs:
  light: {type: enum, values: ["off", "on"]}
  power: {type: real, min: 0, max: 1}
states:
  Dark: {initial: true, outputs: {light: "off", power: 0}}
  Lit: {outputs: {light: "on", power: level}}
on_invalid: Dark
transitions:
  - {name: dim, from: Lit, to: Dark, when: level <= LOW}
  - {name: bright, from: Dark, to: Lit, when: level > LOW}
properties:
  - name: dark_means_off
    requirement: R1
    invariant: level <= LOW -> light == off
  - name: power_follows_level
    requirement: R2
    invariant: power <= level
  - name: on_reachable
    reachable: state == Lit
hazards:
  H1: {description: the lamp glows in the dark, harm: a startled patient, severity: minor}
  H2: {description: the lamp overheats, harm: a burn, severity: serious}
requirements:
  R1: {text: no light when it is dark, hazards: [H1]}
  R2: {text: power never above the level, hazards: [H1, H2]}
"""

# The seeded bug: 'bright' fires from LOW on (>= instead of >), so at level == LOW exactly the
# lamp turns on, and dark_means_off fails.
BUGGY = LAMP.replace("when: level > LOW}", "when: level >= LOW}").replace("lamp", "buggy_lamp")

# A guard the exact abstraction cannot split (level * level is not monotone in its terms):
# no proof, so the fuzz alone must find that power exceeds the level.
UNPROVABLE = (
    LAMP.replace("when: level > LOW}", "when: level * level > LOW * LOW}")
    .replace("power: level}", "power: 1}")
    .replace("name: lamp", "name: unprovable")
)


def _run(pytester: pytest.Pytester, *args: str) -> pytest.RunResult:
    return pytester.runpytest("-p", "no:cacheprovider", "--taskvet-examples=30", *args)


def test_a_passing_spec_gives_one_passing_test_per_property(pytester: pytest.Pytester) -> None:
    pytester.makefile(".yaml", lamp=LAMP)
    result = _run(pytester, "--taskvet", "-v")
    result.assert_outcomes(passed=3)
    result.stdout.fnmatch_lines(
        [
            "*lamp.yaml::dark_means_off PASSED*",
            "*lamp.yaml::power_follows_level PASSED*",
            "*lamp.yaml::on_reachable PASSED*",
        ]
    )


def test_the_plugin_is_off_without_the_option(pytester: pytest.Pytester) -> None:
    pytester.makefile(".yaml", lamp=LAMP)
    pytester.makepyfile(test_plain="def test_plain():\n    assert True\n")
    result = _run(pytester)
    result.assert_outcomes(passed=1)  # the spec is not collected
    assert "lamp.yaml" not in result.stdout.str()


def test_other_yaml_is_not_collected(pytester: pytest.Pytester) -> None:
    pytester.makefile(".yaml", config="name: not a spec\nitems: [1, 2]\n")
    result = _run(pytester, "--taskvet")
    assert result.ret == pytest.ExitCode.NO_TESTS_COLLECTED


def test_a_seeded_bug_fails_with_the_counterexample_table(pytester: pytest.Pytester) -> None:
    pytester.makefile(".yaml", buggy=BUGGY)
    result = _run(pytester, "--taskvet")
    result.assert_outcomes(passed=2, failed=1)
    out = result.stdout.str()
    assert "buggy.yaml::dark_means_off" in out
    result.stdout.fnmatch_lines(
        [
            "*invariant dark_means_off fails: violated at tick 0*",
            "tick*t*level*state*light*power*note*",
            "0 *0.1 *0.2 *Lit *on *0.2 *bright*",
            '{"t": 0.1, "level": 0.2}',
        ]
    )


def test_fuzzing_finds_what_the_abstraction_cannot_prove(pytester: pytest.Pytester) -> None:
    pytester.makefile(".yaml", unprovable=UNPROVABLE)
    result = _run(pytester, "--taskvet", "-rs")
    # power_follows_level fails by fuzzing. So does dark_means_off, by rounding: at
    # level == LOW == 0.2, level * level is 0.04000000000000001 > LOW * LOW (0.04), so the
    # lamp turns on in the dark. on_reachable has no monitor and no proof here: skipped.
    result.assert_outcomes(failed=2, skipped=1)
    result.stdout.fnmatch_lines(
        [
            "*invariant dark_means_off could not be proved (*not monotone*), and the "
            "fuzzed supervisor violates it (seed 0) on the last tick of this trace:*",
            "tick*t*level*state*light*power*note*",
            "0 *0.1 *0.2 *Lit *on *1.0 *bright*",
            "*invariant power_follows_level could not be proved (*not monotone*), and the "
            "fuzzed supervisor violates it (seed 0) on the last tick of this trace:*",
            "tick*t*level*state*light*power*note*",
            "*Lit*on*1.0*bright*",
            "*SKIPPED*reachable has no runtime monitor and no proof*",
        ]
    )


def test_junit_xml_has_hazard_requirement_hash_and_seed(pytester: pytest.Pytester) -> None:
    import hashlib

    path = pytester.makefile(".yaml", lamp=LAMP)
    xml = pytester.path / "report.xml"
    result = _run(pytester, "--taskvet", "--taskvet-seed=7", f"--junitxml={xml}")
    result.assert_outcomes(passed=3)
    cases = {c.get("name"): c for c in ET.parse(xml).getroot().iter("testcase")}
    assert set(cases) == {"dark_means_off", "power_follows_level", "on_reachable"}

    def props(name: str) -> list[tuple[str | None, str | None]]:
        return [(p.get("name"), p.get("value")) for p in cases[name].iter("property")]

    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    assert props("power_follows_level") == [
        ("hazard", "H1"),
        ("hazard", "H2"),
        ("requirement", "R2"),
        ("spec_sha256", sha),
        ("seed", "7"),
    ]
    assert ("hazard", "H1") in props("dark_means_off")
    assert props("on_reachable") == [("requirement", ""), ("spec_sha256", sha), ("seed", "7")]


def test_a_spec_that_does_not_load_is_a_one_line_collection_error(
    pytester: pytest.Pytester,
) -> None:
    pytester.makefile(".yaml", broken=LAMP.replace("to: Dark, when", "to: Darkk, when"))
    result = _run(pytester, "--taskvet")
    assert result.ret == pytest.ExitCode.INTERRUPTED  # collection errors stop the run
    result.stdout.fnmatch_lines(["*broken.yaml:*: unknown target state 'Darkk'*"])
    assert "Traceback" not in result.stdout.str()


def test_the_same_seed_gives_the_same_counterexample(pytester: pytest.Pytester) -> None:
    pytester.makefile(".yaml", unprovable=UNPROVABLE)
    args = ("--taskvet", "--taskvet-seed=3", "-k", "power_follows_level")
    first = _run(pytester, *args).stdout.lines
    second = _run(pytester, *args).stdout.lines

    def table(lines: list[str]) -> list[str]:
        start = next(k for k, line in enumerate(lines) if line.startswith("tick"))
        end = next(k for k in range(start, len(lines)) if lines[k].startswith("trace ("))
        return lines[start:end]

    assert table(first) == table(second)
