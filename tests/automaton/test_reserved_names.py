"""Every word the language reserves is one error at the name's declaration, saying what the
word means and what to write instead; no knock-on error where the name is used."""

from __future__ import annotations

import re
import textwrap

import pytest

from automaton import SpecError, loads
from automaton._loader import RESERVED
from automaton.expr import KEYWORDS

# Each template declares {n} once (the line marked '# here') and uses it elsewhere.
TEMPLATES = {
    "parameter": """\
        parameters: {'{n}': 0.5}  # here
        inputs: {x: {type: real, min: 0, max: 1}}
        states: {A: {initial: true}, B: {}}
        on_invalid: A
        transitions: [{from: A, to: B, when: x > {n}}]
        """,
    "input": """\
        inputs:
          '{n}': {type: bool}  # here
        states: {A: {initial: true}, B: {}}
        on_invalid: A
        transitions: [{from: A, to: B, when: '{n}'}]
        """,
    "output": """\
        outputs:
          '{n}': {type: real, min: 0, max: 1}  # here
        states: {A: {initial: true, outputs: {'{n}': 0}}, B: {outputs: {'{n}': 1}}}
        on_invalid: A
        transitions: []
        """,
    "timer": """\
        inputs: {x: {type: bool}}
        timers:
          '{n}': {while: x}  # here
        states: {A: {initial: true}, B: {}}
        on_invalid: A
        transitions: [{from: A, to: B, when: '{n} > 1', reset: ['{n}']}]
        """,
    "state": """\
        inputs: {x: {type: bool}}
        states:
          A: {}
          '{n}': {initial: true}  # here
        on_invalid: '{n}'
        transitions:
          - {from: '{n}', to: A, when: x and state == {n}}
          - {from: any, except: ['{n}'], to: '{n}', when: not x}
        """,
    "transition": """\
        states: {A: {initial: true}, B: {}}
        on_invalid: A
        transitions:
          - {name: '{n}', from: A, to: B, when: true}  # here
        """,
    "enum value": """\
        inputs:
          m: {type: enum, values: [a, '{n}']}  # here
        states: {A: {initial: true}, B: {}}
        on_invalid: A
        transitions: [{from: A, to: B, when: m == {n}}]
        """,
}
HEAD = "taskvet: 1\nname: reserved\nperiod: 0.1\n"


def spec_text(kind: str, name: str) -> str:
    return HEAD + textwrap.dedent(TEMPLATES[kind]).replace("{n}", name)


def test_the_reserved_words_are_the_expression_keywords_and_the_language_names() -> None:
    assert {"and", "or", "not", "in", "true", "false"} == KEYWORDS
    assert KEYWORDS | {"state", "any", "hold", "prev"} == RESERVED


@pytest.mark.parametrize("kind", sorted(TEMPLATES))
def test_the_templates_load_with_a_free_name(kind: str) -> None:
    loads(spec_text(kind, "free"), "spec.yaml")


@pytest.mark.parametrize("word", sorted(RESERVED))
@pytest.mark.parametrize("kind", sorted(TEMPLATES))
def test_a_reserved_name_is_one_error_at_its_declaration(kind: str, word: str) -> None:
    text = spec_text(kind, word)
    with pytest.raises(SpecError) as info:
        loads(text, "spec.yaml")
    problems = [str(p) for p in info.value.problems]
    assert len(problems) == 1, problems
    (msg,) = problems
    lines = text.splitlines()
    line = next(k for k, x in enumerate(lines, 1) if x.endswith("# here"))
    col = lines[line - 1].index(f"'{word}'") + 1
    assert msg.startswith(f"spec.yaml:{line}:{col}: {kind} name '{word}' is reserved by the "
                          "spec language: it is "), msg
    m = re.search(r"choose another name, e\.g\. '(\w+)'", msg)
    assert m is not None, msg
    # What the message says to write works.
    for instead in re.findall(r"'(\w+)'", msg[m.start():]):
        loads(spec_text(kind, instead), "spec.yaml")


def test_the_membership_keyword_says_how_membership_is_written() -> None:
    with pytest.raises(SpecError) as info:
        loads(spec_text("state", "in"), "spec.yaml")
    (problem,) = info.value.problems
    assert "the membership keyword (x in [A, B])" in problem.message
    assert "e.g. 'In' or 'in_state'" in problem.message


@pytest.mark.parametrize("word", ["On", "Off", "yes", "no", "True", "off"])
def test_a_state_or_enum_value_yaml_reads_as_a_boolean_is_its_name(word: str) -> None:
    text = HEAD + textwrap.dedent(
        f"""\
        inputs: {{x: {{type: bool}}}}
        outputs: {{o: {{type: enum, values: [a, '{word}']}}}}
        states:
          A: {{outputs: {{o: {word}}}}}
          {word}: {{initial: true, outputs: {{o: a}}}}
        on_invalid: {word}
        transitions:
          - {{from: {word}, to: A, when: x}}
          - {{from: any, except: [{word}], to: {word}, when: not x}}
        """
    )
    spec = loads(text, "spec.yaml")
    assert spec.on_invalid == word and spec.initial_state == word
    assert spec.transitions[0].sources == (word,) and spec.transitions[1].target == word
    assert spec.states["A"].outputs["o"] == word


@pytest.mark.parametrize("word", sorted(RESERVED - KEYWORDS))
def test_a_reserved_parameter_in_a_timer_is_one_error_not_one_per_use_of_the_timer(
    word: str,
) -> None:
    # the timer cannot be built without the parameter; its uses are knock-ons of that mistake
    text = HEAD + textwrap.dedent(
        """\
        parameters: {'{n}': 0.5}
        inputs: {x: {type: real, min: 0, max: 1}}
        timers: {band: {while: x < {n}}}
        states: {A: {initial: true}, B: {}}
        on_invalid: A
        transitions:
          - {from: A, to: B, when: band > 1, reset: [band]}
          - {from: B, to: A, when: x > 0.9, reset: [band]}
        """
    ).replace("{n}", word)
    with pytest.raises(SpecError) as info:
        loads(text, "spec.yaml")
    problems = [str(p) for p in info.value.problems]
    assert len(problems) == 1 and f"parameter name '{word}' is reserved" in problems[0], problems


@pytest.mark.parametrize(
    ("declaration", "mistake"),
    [
        ("parameters: {p: half}\ntimers: {band: {while: x < 0.5}}",
         "parameter p must be a number"),
        ("parameters: {p: 0.5}\ntimers: {band: {while: xx < p}}", "unknown name 'xx'"),
        ("parameters: {p: 0.5}\ntimers: {band: {}}", "timer band needs 'while: EXPR'"),
    ],
)
def test_a_declaration_with_a_mistake_is_one_error_and_its_uses_none(
    declaration: str, mistake: str
) -> None:
    text = HEAD + declaration + "\n" + textwrap.dedent(
        """\
        inputs: {x: {type: real, min: 0, max: 1}}
        states: {A: {initial: true}, B: {}}
        on_invalid: A
        transitions:
          - {from: A, to: B, when: band > 1 and x < p, reset: [band]}
          - {from: B, to: A, when: x > 0.9, reset: [band]}
        """
    )
    with pytest.raises(SpecError) as info:
        loads(text, "spec.yaml")
    problems = [str(p) for p in info.value.problems]
    assert len(problems) == 1 and mistake in problems[0], problems
