"""Unit tests of the pure speech modules: tokens, numbers, grammar loading, matching, context,
clamping, ambiguity and routing."""

from __future__ import annotations

import math
import tomllib

import pytest

from kagami.protocol import (EStopSpec, HandCommandSpec, NudgeSpec, RejectionSpec, ResetSpec, ResumeSpec,
                             StopSpec)
from kagami.speech.context import Context
from kagami.speech.grammar import DEFAULT_GRAMMAR, GrammarError, grammar_from_dict, load_grammar
from kagami.speech.numbers import parse_numbers
from kagami.speech.parser import parse
from kagami.speech.routing import Route, route
from kagami.speech.tokens import drop_phrases, tokenize

G = load_grammar()


def _doc() -> dict:
    return tomllib.loads(DEFAULT_GRAMMAR.read_text())


def test_tokenize_drops_case_and_punctuation() -> None:
    assert tokenize("Move the RIGHT-hand up 5cm, please!") == ("move", "the", "right", "hand", "up", "5", "cm", "please")
    assert tokenize("that's 2,5 cm") == ("thats", "2.5", "cm")
    assert drop_phrases(("can", "you", "stop", "please"), (("can", "you"), ("please",))) == ("stop",)


@pytest.mark.parametrize(("words", "value"), [
    ("5", 5), ("2.5", 2.5), ("five", 5), ("twenty five", 25), ("ninety nine", 99), ("one hundred", 100),
    ("two hundred and twelve", 212), ("two point five", 2.5), ("zero point oh five", 0.05), ("half", 0.5),
    ("half a", 0.5), ("three and a half", 3.5), ("a", 1), ("nineteen", 19)])
def test_numbers_in_words(words: str, value: float) -> None:
    tokens = tuple(words.split())
    full = [v for v, end in parse_numbers(tokens, 0, G.numbers) if end == len(tokens)]
    assert full and full[-1] == pytest.approx(value)


def test_every_direction_is_a_robot_frame_axis() -> None:
    axes = {p.entry: p.value for p in G.categories["direction"]}
    assert axes["forward"] == (1.0, 0.0, 0.0) and axes["back"] == (-1.0, 0.0, 0.0)
    assert axes["left"] == (0.0, 1.0, 0.0) and axes["right"] == (0.0, -1.0, 0.0)
    assert axes["up"] == (0.0, 0.0, 1.0) and axes["down"] == (0.0, 0.0, -1.0)


@pytest.mark.parametrize("length_cm", [0.1, 1, 5, 9.9, 10, 10.1, 25, 100, 1000])
def test_nudge_length_is_clamped_to_the_limit(length_cm: float) -> None:
    for max_step in (None, 0.03):
        p = parse(f"move right hand forward {length_cm} cm", G, Context(), max_step)
        limit = G.max_step_m if max_step is None else max_step
        assert isinstance(p.spec, NudgeSpec)
        norm = math.sqrt(sum(v * v for v in p.spec.displacement))
        assert norm == pytest.approx(min(length_cm / 100, limit))
        assert norm <= limit + 1e-12
        assert ("clamped" in p.describe) == (length_cm / 100 > limit)


def test_default_step_applies_without_an_amount() -> None:
    p = parse("move left hand down", G)
    assert p.spec == NudgeSpec(descriptor="left_wrist", displacement=[0.0, 0.0, -G.default_step_m])


def test_context_is_set_by_nudges_and_forgotten_by_stop_reset_estop() -> None:
    nudge = NudgeSpec(descriptor="right_wrist", displacement=[0.0, 0.0, 0.01])
    ctx = Context().after(nudge)
    assert ctx.last_nudge == nudge and ctx.last_descriptor == "right_wrist"
    assert ctx.after(HandCommandSpec(side="left", action="open")) == ctx
    assert ctx.after(ResumeSpec()) == ctx
    assert ctx.after(RejectionSpec(reason="x")) == ctx
    for spec in (StopSpec(), ResetSpec(), EStopSpec()):
        assert ctx.after(spec) == Context()


def test_rejection_keeps_the_context() -> None:
    first = parse("move right hand up 1 cm", G)
    rejected = parse("fly", G, first.context)
    assert not rejected.accepted and rejected.context == first.context
    assert parse("again", G, rejected.context).spec == first.spec


def test_two_meanings_are_rejected_as_ambiguous() -> None:
    doc = _doc()
    doc["categories"]["hand_action"]["open"]["phrases"].append("drop")  # 'drop' now also opens a hand
    g = grammar_from_dict(doc)
    p = parse("drop the right hand", g)
    assert isinstance(p.spec, RejectionSpec) and "ambiguous" in p.spec.reason
    assert parse("drop the right hand", G).spec == NudgeSpec(descriptor="right_wrist", displacement=[0.0, 0.0, -0.02])


def test_grammar_is_data_a_new_phrase_needs_no_code() -> None:
    doc = _doc()
    doc["categories"]["direction"]["up"]["phrases"].append("skyward")
    g = grammar_from_dict(doc)
    assert parse("move right hand skyward", g).spec == NudgeSpec(descriptor="right_wrist", displacement=[0.0, 0.0, 0.02])
    assert not parse("move right hand skyward", G).accepted


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.pop("rules"), "missing section [rules]"),
    (lambda d: d["rules"][0].update(command="dance"), "command must be one of"),
    (lambda d: d["rules"][0]["patterns"].append("<colour> hand"), "unknown category 'colour'"),
    (lambda d: d["rules"][0]["patterns"].append("<@nothing>"), "unknown sub-pattern 'nothing'"),
    (lambda d: d["categories"]["direction"]["up"].update(value=[0, 0, 2]), "unit 3-vector"),
    (lambda d: d["categories"]["unit"]["cm"].update(value=-1), "positive length"),
    (lambda d: d["limits"].update(default_step_m=1.0), "default_step_m <= max_step_m"),
    (lambda d: d["descriptors"].pop("left"), "lacks left"),
])
def test_bad_grammars_are_refused_with_a_reason(edit, message: str) -> None:
    doc = _doc()
    edit(doc)
    with pytest.raises(GrammarError, match=message.replace("[", r"\[").replace("]", r"\]")):
        grammar_from_dict(doc, "test.toml")


def test_unreadable_grammar_file(tmp_path) -> None:
    with pytest.raises(GrammarError, match="cannot read grammar"):
        load_grammar(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("this is = = not toml")
    with pytest.raises(GrammarError, match="not valid TOML"):
        load_grammar(bad)


def test_routing() -> None:
    hand = HandCommandSpec(side="both", action="close")
    assert route(hand) == Route(hand=hand)
    assert route(StopSpec()).servo == "stop" and route(ResumeSpec()).servo == "resume"
    assert route(EStopSpec()).servo == "estop" and route(ResetSpec()).servo == "reset"
    assert route(NudgeSpec(descriptor="left_wrist", displacement=[0.0, 0.0, 0.01])) == Route()
    assert route(RejectionSpec(reason="no")) == Route()


def test_rejections_never_carry_a_motion() -> None:
    for text in ["move", "up", "hand", "move the", "right", "left left left", "5 cm", "again again again",
                 "close", "open", "move right hand up 5 cm and left hand down", "move right hand up 5 kg"]:
        p = parse(text, G)
        assert not isinstance(p.spec, (NudgeSpec, HandCommandSpec)), (text, p.spec)
