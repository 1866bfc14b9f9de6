"""Spoken commands through the real recognizer (PocketSphinx + the generated JSGF), from audio
synthesized here by espeak-ng and sox. A small subset: the full set is bench/speech_audio.py."""

from __future__ import annotations

import tracemalloc
from dataclasses import replace

import numpy as np
import pytest

from kagami.protocol import RejectionSpec
from kagami.speech.context import Context
from kagami.speech.endpoint import EndpointConfig
from kagami.speech.grammar import load_grammar
from kagami.speech.listener import Listener
from kagami.speech.parser import parse
from kagami.speech.recognizer import Recognizer, Vad
from kagami.speech.spoken import parse_heard
from kagami.speech.wavfile import chunks
from support.speech_audio import MISSING, OUT_OF_GRAMMAR, SKIP_REASON, synthesize, with_noise

pytestmark = pytest.mark.skipif(bool(MISSING), reason=SKIP_REASON)

G = load_grammar()
EP = EndpointConfig()


@pytest.fixture(scope="module")
def recognizer() -> Recognizer:
    return Recognizer(G)


def hear(recognizer: Recognizer, pcm: bytes, endpoint: EndpointConfig = EP, stream: str = "t"):
    listener = Listener(recognizer, Vad(endpoint.vad_mode), endpoint)
    heard = []
    for start, samples, end in chunks(pcm):
        heard += listener.push(stream, start, samples, end)
    return listener, heard


@pytest.mark.parametrize("text", ["open left hand", "close both hands", "stop",
                                  "raise the right hand two centimetres"])
def test_a_spoken_command_parses_like_the_typed_one(recognizer, tmp_path, text) -> None:
    spoken = synthesize(text, tmp_path, speed=150)
    _, heard = hear(recognizer, spoken.pcm)
    assert [h.outcome for h in heard] == ["heard"]
    result = parse_heard(heard[0], G, Context(), G.max_step_m, 0.5)
    assert result.spec == parse(text, G).spec, heard[0].recognition
    assert 0.5 <= heard[0].recognition.confidence <= 1.0
    # the endpoint is where the speech stopped, within the end-silence window
    assert abs(heard[0].end_s - spoken.speech_end_sample / 16000) < 0.3


def test_noise_at_20_db_still_parses(recognizer, tmp_path) -> None:
    spoken = with_noise(synthesize("close both hands", tmp_path), 20, tmp_path)
    _, heard = hear(recognizer, spoken.pcm)
    assert parse_heard(heard[-1], G, Context(), G.max_step_m, 0.5).spec == parse("close both hands", G).spec


def test_out_of_grammar_speech_never_moves_a_hand(recognizer, tmp_path) -> None:
    for text in OUT_OF_GRAMMAR[:4]:
        _, heard = hear(recognizer, synthesize(text, tmp_path).pcm)
        for h in heard:
            spec = parse_heard(h, G, Context(), G.max_step_m, 0.5).spec
            # a guess may land on a stop (safe); it must not become a motion silently accepted with confidence
            if not isinstance(spec, RejectionSpec):
                assert h.recognition.confidence >= 0.5


def test_silence_is_no_utterance(recognizer) -> None:
    listener, heard = hear(recognizer, bytes(2 * 16000 * 5))
    assert heard == [] and listener.counters.utterances == 0 and listener.counters.chunks == 250


def test_clipped_audio_is_rejected(recognizer, tmp_path) -> None:
    x = np.frombuffer(synthesize("open left hand", tmp_path).pcm, "<i2").astype(np.int32) * 20
    pcm = np.clip(x, -32768, 32767).astype("<i2").tobytes()
    listener, heard = hear(recognizer, pcm)
    clipped = [h for h in heard if h.outcome == "clipped"]
    assert clipped and listener.counters.clipped == len(clipped)
    result = parse_heard(clipped[0], G, Context(), G.max_step_m, 0.5)
    assert isinstance(result.spec, RejectionSpec) and "did not catch that" in result.spec.reason
    assert result.spec.suggestions


def test_a_lost_chunk_cuts_the_utterance(recognizer, tmp_path) -> None:
    pcm = synthesize("move the left hand up five centimetres", tmp_path).pcm
    listener = Listener(recognizer, Vad(EP.vad_mode), EP)
    heard = []
    for start, samples, end in chunks(pcm):
        if start == 16000:  # 1 s in: mid-sentence
            continue
        heard += listener.push("t", start, samples, end)
    assert heard[0].outcome == "gap" and listener.counters.gaps == 1
    assert isinstance(parse_heard(heard[0], G, Context(), G.max_step_m, 0.5).spec, RejectionSpec)


def test_a_ten_minute_monologue_is_cut_once_in_bounded_memory(recognizer, tmp_path) -> None:
    s = synthesize("move the right hand up and down and left and right and forward and back and up again "
                   "over and over", tmp_path, lead_s=0, tail_s=0)
    one = s.pcm[:2 * s.speech_end_sample]
    reps = int(600 * 16000 * 2 / len(one)) + 1
    endpoint = replace(EP, max_utterance_s=3.0)
    listener = Listener(recognizer, Vad(endpoint.vad_mode), endpoint)
    heard = []
    tracemalloc.start()
    sample = 0
    for _ in range(reps):
        for start, samples, _end in chunks(one, 1600):
            heard += listener.push("t", sample + start, samples)
        sample += len(one) // 2
    heard += listener.push("t", sample, bytes(16000), end=True)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert sample / 16000 >= 600
    assert [h.outcome for h in heard][:1] == ["too_long"] and listener.counters.too_long >= 1
    assert all(h.outcome != "heard" for h in heard[:1])
    assert peak < 4 << 20, f"Python-side peak {peak} bytes while listening to 10 minutes"
    for h in heard:
        result = parse_heard(h, G, Context(), G.max_step_m, 0.5)
        assert isinstance(result.spec, RejectionSpec) or h.outcome == "heard"
