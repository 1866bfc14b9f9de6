"""The phrasing table: at least 60 utterances with their exact parse or their rejection reason
(paper Section V). Each row: (utterances said before, in the same context), the utterance, and
the expected command. Displacements are in the robot base frame (x forward, y left, z up)."""

from __future__ import annotations

import pytest

from kagami.protocol import (EStopSpec, HandCommandSpec, NudgeSpec, RejectionSpec, ResetSpec, ResumeSpec,
                             StopSpec)
from kagami.speech.context import Context
from kagami.speech.grammar import load_grammar
from kagami.speech.parser import parse

G = load_grammar()
R, L = "right_wrist", "left_wrist"
IN = 0.0254


def N(d: str, x: float, y: float, z: float) -> NudgeSpec:
    return NudgeSpec(descriptor=d, displacement=[x, y, z])


def H(side: str, action: str) -> HandCommandSpec:
    return HandCommandSpec(side=side, action=action)  # type: ignore[arg-type]


def REJ(reason_part: str) -> tuple[str, str]:
    return ("reject", reason_part)


ACCEPTED = [
    # the paper's and the examples
    ((), "move right hand forward", N(R, 0.02, 0, 0)),
    ((), "Move Right Hand Forward", N(R, 0.02, 0, 0)),
    ((), "move the left hand up 5 centimetres", N(L, 0, 0, 0.05)),
    ((), "right hand back a little", N(R, -0.01, 0, 0)),
    ((), "open left hand", H("left", "open")),
    ((), "Open Left Hand.", H("left", "open")),
    ((), "close both hands", H("both", "close")),
    ((), "stop", StopSpec()),
    ((), "resume", ResumeSpec()),
    ((), "emergency stop", EStopSpec()),
    # numbers in digits and words, all units
    ((), "move right hand up 5 cm", N(R, 0, 0, 0.05)),
    ((), "move right hand up 5cm", N(R, 0, 0, 0.05)),
    ((), "move right hand up five centimeters", N(R, 0, 0, 0.05)),
    ((), "move the right hand down 30 mm", N(R, 0, 0, -0.03)),
    ((), "move the right hand down thirty millimetres", N(R, 0, 0, -0.03)),
    ((), "move left hand forward 2.5 cm", N(L, 0.025, 0, 0)),
    ((), "move left hand forward two point five centimetres", N(L, 0.025, 0, 0)),
    ((), "move left hand left twenty five mm", N(L, 0, 0.025, 0)),
    ((), "move left hand left twenty-five mm", N(L, 0, 0.025, 0)),
    ((), "move the right hand right 0.05 m", N(R, 0, -0.05, 0)),
    ((), "move the right hand right 0,05 metres", N(R, 0, -0.05, 0)),
    ((), "move right hand up 1 inch", N(R, 0, 0, IN)),
    ((), "move right hand up two inches", N(R, 0, 0, 2 * IN)),
    ((), "lower the left hand an inch", N(L, 0, 0, -IN)),
    ((), "move right hand up half a centimetre", N(R, 0, 0, 0.005)),
    ((), "move right hand up two and a half centimetres", N(R, 0, 0, 0.025)),
    ((), "move right hand up by 3 cm", N(R, 0, 0, 0.03)),
    ((), "move right hand 3 cm up", N(R, 0, 0, 0.03)),
    ((), "move left hand up one hundred mm", N(L, 0, 0, 0.10)),
    # synonyms and word orders
    ((), "raise the right hand", N(R, 0, 0, 0.02)),
    ((), "lift left arm 2 cm", N(L, 0, 0, 0.02)),
    ((), "lower right wrist a bit", N(R, 0, 0, -0.01)),
    ((), "move right hand toward me", N(R, -0.02, 0, 0)),
    ((), "move the right hand towards me a little", N(R, -0.01, 0, 0)),
    ((), "move left hand away from me 4 cm", N(L, 0.04, 0, 0)),
    ((), "push the left hand forward a lot", N(L, 0.05, 0, 0)),
    ((), "shift left hand to the left 10 mm", N(L, 0, 0.01, 0)),
    ((), "right hand to the right slightly", N(R, 0, -0.01, 0)),
    ((), "move your right hand higher", N(R, 0, 0, 0.02)),
    ((), "right up 1 cm", N(R, 0, 0, 0.01)),
    ((), "left gripper down", N(L, 0, 0, -0.02)),
    ((), "please move the right hand up 2 cm", N(R, 0, 0, 0.02)),
    ((), "robot, could you move the left hand back 1 cm, please?", N(L, -0.01, 0, 0)),
    # clamping to the maximum step
    ((), "move right hand up 50 cm", N(R, 0, 0, 0.10)),
    ((), "move left hand forward 2 m", N(L, 0.10, 0, 0)),
    # hands
    ((), "close right hand", H("right", "close")),
    ((), "open both hands", H("both", "open")),
    ((), "release the right gripper", H("right", "open")),
    ((), "grab with the left hand", H("left", "close")),
    ((), "let go of the left hand", H("left", "open")),
    ((), "right hand close", H("right", "close")),
    ((), "grasp with both hands", H("both", "close")),
    # modes
    ((), "halt", StopSpec()),
    ((), "hold still", StopSpec()),
    ((), "that's enough", StopSpec()),
    ((), "STOP!", StopSpec()),
    ((), "continue", ResumeSpec()),
    ((), "carry on", ResumeSpec()),
    ((), "e-stop", EStopSpec()),
    ((), "Emergency!", EStopSpec()),
    ((), "reset", ResetSpec()),
    ((), "clear nudges", ResetSpec()),
    # safety keywords outside the grammar still stop (never an unsafe guess)
    ((), "please stop moving the left hand", StopSpec()),
    ((), "no no stop stop", StopSpec()),
    ((), "this is an emergency", EStopSpec()),
    # context: again / more / it
    (("move right hand up 2 cm",), "again", N(R, 0, 0, 0.02)),
    (("move left hand back 1 cm",), "more", N(L, -0.01, 0, 0)),
    (("move left hand back 1 cm",), "once more", N(L, -0.01, 0, 0)),
    (("move right hand up 2 cm",), "a little more", N(R, 0, 0, 0.01)),
    (("move right hand up 2 cm",), "3 cm more", N(R, 0, 0, 0.03)),
    (("move right hand up 2 cm", "open left hand"), "again", N(R, 0, 0, 0.02)),
    (("move right hand up 2 cm", "again"), "again", N(R, 0, 0, 0.02)),
    (("move right hand up 80 cm",), "again", N(R, 0, 0, 0.10)),
    (("move left hand up 1 cm",), "move it forward 2 cm", N(L, 0.02, 0, 0)),
    (("move left hand up 1 cm",), "raise it a bit", N(L, 0, 0, 0.01)),
]

REJECTED = [
    ((), "", REJ("empty utterance")),
    ((), "?!", REJ("empty utterance")),
    ((), "please", REJ("only filler words")),
    ((), "fly to the moon", REJ("not in the grammar: 'fly', 'moon'")),
    ((), "wave your right hand", REJ("not in the grammar: 'wave'")),
    ((), "move right hand up 5", REJ("a distance needs a unit")),
    ((), "move right hand up five", REJ("a distance needs a unit")),
    ((), "move hand up", REJ("say which hand")),
    ((), "open the hand", REJ("say which hand")),
    ((), "move up", REJ("say which hand")),
    ((), "move right hand", REJ("say a direction")),
    ((), "move both hands up", REJ("one hand at a time")),
    ((), "move right hand up 0 cm", REJ("greater than zero")),
    ((), "again", REJ("nothing to repeat")),
    ((), "more", REJ("nothing to repeat")),
    (("move right hand up 2 cm", "stop"), "again", REJ("nothing to repeat")),
    (("move right hand up 2 cm", "reset"), "more", REJ("nothing to repeat")),
    (("move right hand up 2 cm", "emergency stop"), "again", REJ("nothing to repeat")),
    ((), "move it up", REJ("refers to no hand")),
    ((), "up right move hand", REJ("no rule of the grammar matches")),
]

TABLE = ACCEPTED + REJECTED


def _run(before: tuple[str, ...], text: str):
    ctx = Context()
    for b in before:
        ctx = parse(b, G, ctx).context
    return parse(text, G, ctx)


def test_table_is_large_enough() -> None:
    assert len(TABLE) >= 60
    assert len({(b, t) for b, t, _ in TABLE}) == len(TABLE), "duplicate rows"


@pytest.mark.parametrize(("before", "text", "expected"), ACCEPTED, ids=[t or "<empty>" for _, t, _ in ACCEPTED])
def test_accepted_phrasing(before: tuple[str, ...], text: str, expected: object) -> None:
    result = _run(before, text)
    assert result.accepted, result.describe
    if isinstance(expected, NudgeSpec):
        assert isinstance(result.spec, NudgeSpec), result.describe
        assert result.spec.descriptor == expected.descriptor
        assert result.spec.displacement == pytest.approx(expected.displacement, abs=1e-12)
    else:
        assert result.spec == expected, result.describe
    assert result.describe


@pytest.mark.parametrize(("before", "text", "expected"), REJECTED, ids=[t or "<empty>" for _, t, _ in REJECTED])
def test_rejected_phrasing(before: tuple[str, ...], text: str, expected: tuple[str, str]) -> None:
    result = _run(before, text)
    assert isinstance(result.spec, RejectionSpec), f"{text!r} was accepted as {result.spec}"
    assert expected[1] in result.spec.reason
    assert 1 <= len(result.spec.suggestions) <= 3
    for s in result.spec.suggestions:  # every suggestion is itself a valid command
        assert parse(s, G, Context(last_nudge=N(R, 0, 0, 0.01))).accepted, s
