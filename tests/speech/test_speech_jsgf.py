"""The recognizer's JSGF grammar is generated from grammar.toml: every typed phrasing of the
phrasing table is speakable, and what the recognizer can say parses (nothing else is)."""

from __future__ import annotations

import random

import pytest

from kagami.speech.grammar import grammar_from_dict, load_grammar
from kagami.speech.jsgf import generate, spoken_form
from kagami.protocol import EStopSpec, StopSpec
from kagami.speech.parser import parse, readings
from kagami.speech.recognizer import Recognizer

from speech.test_speech_phrases import ACCEPTED

G = load_grammar()


@pytest.fixture(scope="module")
def recognizer() -> Recognizer:
    return Recognizer(G)


def test_shipped_grammar_is_fully_speakable(recognizer: Recognizer) -> None:
    assert recognizer.jsgf.unspeakable == ()
    assert recognizer.jsgf.words <= G.vocabulary


@pytest.mark.parametrize("before, text, expected", ACCEPTED, ids=[r[1] for r in ACCEPTED])
def test_every_typed_phrasing_is_speakable(recognizer: Recognizer, before, text, expected) -> None:
    said = spoken_form(text, G)
    if not readings(tuple(said.split()), G):
        # outside the grammar, stopped by a safety keyword: typed only (speech says the stop rule itself)
        assert isinstance(expected, (StopSpec, EStopSpec)), text
        assert not recognizer.accepts(said)
        return
    assert recognizer.accepts(said), f"{text!r} said as {said!r} is not in the spoken grammar"


def test_spoken_form_says_digits_as_words() -> None:
    assert spoken_form("move left hand forward 2.5 cm, please", G) == "move left hand forward two point five cm"
    assert spoken_form("the right hand right 0,05 m", G) == "the right hand right zero point zero five m"
    assert spoken_form("up 125 mm", G) == "up one hundred twenty five mm"
    assert parse(spoken_form("move the right hand down 30 mm", G), G).spec == parse("move the right hand down 30 mm", G).spec



def test_out_of_grammar_sentences_are_not_speakable(recognizer: Recognizer) -> None:
    for text in ("move the left foot up", "what time is it", "open the door", "move right hand", "hands up five",
                 "move right hand up five", "left hand up five centimetres centimetres"):
        assert not recognizer.accepts(text), text


def test_sampled_speakable_sentences_all_parse(recognizer: Recognizer) -> None:
    """Random walks through the grammar's patterns, said as words: each is accepted by the spoken
    grammar and parses to a command (or a context/both-hands refusal, never 'not in the grammar')."""
    rng = random.Random(16)
    checked = 0
    for rule in G.rules:
        for pattern in rule.patterns:
            for _ in range(6):
                words = _walk(pattern.elements, rng)
                said = " ".join(words)
                assert recognizer.accepts(said), said
                p = parse(said, G)
                assert p.accepted or "grammar" not in p.spec.reason, (said, p.describe)
                checked += 1
    assert checked > 100


def _walk(elements, rng: random.Random) -> list[str]:
    out: list[str] = []
    for e in elements:
        if e.optional and rng.random() < 0.5:
            continue
        if e.kind == "word":
            out.append(e.name)
        elif e.kind == "cat":
            out += rng.choice(G.categories[e.name]).tokens
        elif e.kind == "number":
            out += rng.choice([["five"], ["twenty", "five"], ["two", "point", "five"], ["half", "a"],
                               ["one", "hundred"], ["two", "and", "a", "half"]])
        else:
            out += _walk(rng.choice(G.subpatterns[e.name]).elements, rng)
    return out


def test_a_word_without_pronunciation_drops_its_phrase_and_says_so() -> None:
    data = {"limits": {"max_step_m": 0.1, "default_step_m": 0.02}, "descriptors": {"left": "l", "right": "r"},
            "numbers": {"hundred": "hundred", "point": "point", "half": ["half"], "units": {"one": 1},
                        "tens": {"twenty": 20}},
            "categories": {"side": {"left": {"value": "left", "phrases": ["left", "port"]}}},
            "rules": [{"command": "stop", "patterns": ["stop", "zorp"]},
                      {"command": "hand", "patterns": ["open <side> hand"]}]}
    g = grammar_from_dict(data)
    j = generate(g, lambda w: w not in ("zorp", "port"))
    assert "zorp" not in j.text and "port" not in j.text and "left" in j.text
    assert any("zorp" in u for u in j.unspeakable) and any("port" in u for u in j.unspeakable)
    with pytest.raises(ValueError, match="no rule"):
        generate(g, lambda w: False)


def test_fillers_around_a_command_are_bounded(recognizer: Recognizer) -> None:
    assert recognizer.accepts("robot could you open left hand please")
    assert recognizer.accepts("open left hand")
    assert not recognizer.accepts("ok ok ok open left hand")  # at most two before
    assert not recognizer.accepts("open left hand please thank you")  # at most one after
    assert not recognizer.accepts("could you ok")  # fillers alone are no command
