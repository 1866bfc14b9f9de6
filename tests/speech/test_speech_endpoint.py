"""Voice-activity endpointing as a state machine over speech / non-speech frames."""

from __future__ import annotations

import pytest

from kagami.speech.endpoint import Audio, End, EndpointConfig, Endpointer, Start

F = 0.03
CFG = EndpointConfig(start_s=0.09, end_silence_s=0.21, preroll_s=0.3, max_utterance_s=2.0)


def run(pattern: list[bool], cfg: EndpointConfig = CFG) -> tuple[Endpointer, list]:
    ep = Endpointer(cfg, F)
    events = []
    for i, speech in enumerate(pattern):
        events += ep.push(i.to_bytes(4, "little"), speech)
    return ep, events


def test_silence_makes_no_utterance() -> None:
    ep, events = run([False] * 1000)
    assert events == [] and ep.state == "idle"
    assert len(ep._ring) <= 13  # the pre-roll ring is all that is kept


def test_one_utterance_with_preroll_and_end_at_the_silence() -> None:
    pattern = [False] * 20 + [True] * 30 + [False] * 10
    _, events = run(pattern)
    start, *audio, end = events[:-1] + [events[-1]]
    assert isinstance(start, Start) and isinstance(end, End) and end.reason == "silence"
    assert len(start.frames) == 13  # 10 frames of pre-roll + the 3 that started it
    assert start.frames[-1] == (22).to_bytes(4, "little")
    assert start.at_s == pytest.approx(10 * F)
    assert end.at_s == pytest.approx(50 * F)  # speech stopped at frame 50
    assert end.speech_s == pytest.approx(30 * F)
    assert all(isinstance(a, Audio) for a in audio) and len(audio) == 27 + 7


def test_short_pauses_do_not_split_an_utterance() -> None:
    pattern = [True] * 10 + [False] * 5 + [True] * 10 + [False] * 8
    _, events = run(pattern)
    assert sum(isinstance(e, Start) for e in events) == 1 and sum(isinstance(e, End) for e in events) == 1


def test_a_click_does_not_start_an_utterance() -> None:
    _, events = run([False, True, True, False] * 50)
    assert events == []


def test_a_monologue_is_cut_once_and_ignored_until_silence() -> None:
    ten_minutes = int(600 / F)
    ep, events = run([True] * ten_minutes + [False] * 10 + [True] * 5 + [False] * 8)
    ends = [e for e in events if isinstance(e, End)]
    assert [e.reason for e in ends] == ["too_long", "silence"]
    assert ends[0].speech_s == pytest.approx(2.0, abs=F)
    audio = sum(isinstance(e, Audio) for e in events)
    assert audio < 2 * 2.0 / F  # frames handed on: the cut utterance and the short one only


def test_flush_ends_an_utterance_in_progress() -> None:
    ep, events = run([True] * 10)
    assert isinstance(events[0], Start)
    ends = ep.flush("gap")
    assert [e.reason for e in ends] == ["gap"] and ep.state == "idle"
    assert ep.flush("stream_end") == []


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="vad-mode"):
        Endpointer(EndpointConfig(vad_mode=5), F)
    with pytest.raises(ValueError, match="> 0"):
        Endpointer(EndpointConfig(end_silence_s=0), F)
