"""Spoken commands on a real Zenoh bus: AudioChunk on speech/audio -> the speech service process ->
SpeechCommand (spoken, with confidence) and the same routing as typed commands; bad audio (wrong
rate, a truncated chunk, silence, clipping, a flood, a 10-minute monologue) is counted in health,
moves nothing and leaves the service alive with bounded memory."""

from __future__ import annotations

import time

import numpy as np
import pytest

from kagami.protocol import (AudioChunk, HandCommand, HandCommandSpec, RejectionSpec, ServiceHealth, ServoCommand,
                             SpeechCommand, decode, encode)
from kagami.protocol.errors import DecodeError
from kagami.protocol.binary import MAGIC, PREFIX
from kagami.speech.cli import send_wav
from support.speech_audio import MISSING, SKIP_REASON, synthesize

pytestmark = pytest.mark.skipif(bool(MISSING), reason=SKIP_REASON)


@pytest.fixture
def speech(bus, start_service):
    commands = bus.collect("speech/command", SpeechCommand)
    hands = bus.collect("hands/command", HandCommand)
    servo = bus.collect("servo/command", ServoCommand)
    health = bus.collect("health/speech", ServiceHealth)
    proc = start_service("speech", "--max-utterance-s", "3", timeout=90)
    pub = bus.publisher("speech/audio", AudioChunk)
    assert pub.wait_matched(20)
    # a put right after the remote subscriber appears may be lost: warm up with silence until the
    # service counts a chunk (a command whose first chunks were lost would be heard cut short)
    deadline, i = time.monotonic() + 90, 0
    while not any(m.counters.get("audio_chunks", 0) for m in health.messages):
        assert time.monotonic() < deadline, proc.output()
        pub.put(AudioChunk(header=pub.header(), sample_rate=16000, start_sample=i * 1600, samples=bytes(3200),
                           stream="warm-up"))
        i += 1
        time.sleep(0.2)
    return proc, pub, commands, hands, servo, health


def _counters(health, predicate, timeout: float = 300.0) -> dict[str, int]:
    try:
        return dict(health.wait_for(lambda m: predicate(m.counters), timeout=timeout).counters)
    except TimeoutError:
        last = health.messages[-1].counters if health.messages else None
        raise AssertionError(f"health never got there; last counters: {last}") from None


def _rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise AssertionError("no VmRSS")  # pragma: no cover - Linux only


def _no_motion(commands, hands, servo) -> None:
    for c in commands.messages:
        assert isinstance(c.command, RejectionSpec), c
    assert not hands.messages and not servo.messages


def test_a_spoken_command_is_parsed_routed_and_marked_spoken(speech, tmp_path) -> None:
    proc, pub, commands, hands, servo, _ = speech
    spoken = synthesize("open left hand", tmp_path, speed=150)
    send_wav(pub, spoken.pcm, "take1")  # paced: nothing dropped
    c = commands.wait_for(lambda m: m.spoken, timeout=180)
    assert c.command == HandCommandSpec(side="left", action="open"), (c, proc.output())
    assert 0.5 <= c.confidence <= 1.0 and "open" in c.text
    assert c.header.origin is not None and c.header.origin.source == pub.header().source
    h = hands.wait_for(timeout=10)
    assert (h.side, h.action) == ("left", "open")
    assert not servo.messages


def _odd_byte_chunk(pub) -> bytes:
    """A well-framed binary AudioChunk whose blob has an odd byte count (half a sample)."""
    payload = encode(AudioChunk(header=pub.header(), sample_rate=16000, start_sample=0, samples=bytes(640)))
    magic, version, sid, reserved, meta, blob = PREFIX.unpack_from(payload)
    assert magic == MAGIC and blob == 640
    return PREFIX.pack(magic, version, sid, reserved, meta, blob - 1) + payload[PREFIX.size:-1]


def test_malformed_chunks_are_counted_and_survived(bus, speech, tmp_path) -> None:
    proc, pub, commands, hands, servo, health = speech
    payload = encode(AudioChunk(header=pub.header(), sample_rate=16000, start_sample=0, samples=bytes(640)))
    assert b'"sample_rate":16000' in payload
    bad = {"44100 Hz": payload.replace(b'"sample_rate":16000', b'"sample_rate":44100'),  # wrong rate
           "not a whole number of int16 samples": _odd_byte_chunk(pub),  # half a sample short
           "truncated": payload[:-100],  # cut short: the prefix announces more
           "looks like JSON": b'{"header": 1, "sample_rate": 16000, "samples": ""}'}  # JSON, not binary
    c0 = health.messages[-1].counters.get("audio_chunks", 0)
    for why, raw in bad.items():  # each fails for its own reason, not a framing accident
        with pytest.raises(DecodeError, match=why):
            decode(raw, AudioChunk)
        bus.put_raw("speech/audio", raw)
    c = _counters(health, lambda c: c.get("decode_errors:speech/audio", 0) >= 4, timeout=60)
    assert c.get("audio_chunks", 0) == c0, "a malformed chunk reached the recognizer"
    # the service still hears a good command afterwards
    send_wav(pub, synthesize("close both hands", tmp_path, speed=150).pcm, "after")
    spoken = commands.wait_for(lambda m: m.spoken, timeout=180)
    assert spoken.command == HandCommandSpec(side="both", action="close"), (spoken, proc.output())
    assert proc.proc.poll() is None


def test_silence_and_clipping_are_counted_and_move_nothing(speech, tmp_path) -> None:
    proc, pub, commands, hands, servo, health = speech
    c0 = health.messages[-1].counters.get("audio_chunks", 0)
    send_wav(pub, bytes(2 * 16000 * 3), "silence")  # 3 s in 20 ms chunks, paced (a burst may be dropped in transit)
    _counters(health, lambda c: c.get("audio_chunks", 0) >= 150 + c0, timeout=180)
    time.sleep(0.5)
    assert not commands.messages, "silence became a command"
    x = np.frombuffer(synthesize("open left hand", tmp_path).pcm, "<i2").astype(np.int32) * 20
    send_wav(pub, np.clip(x, -32768, 32767).astype("<i2").tobytes(), "clipped")
    c = commands.wait_for(lambda m: m.spoken, timeout=180)
    assert isinstance(c.command, RejectionSpec) and "clipped" in c.command.reason, c
    assert c.command.suggestions
    _counters(health, lambda c: c.get("audio_clipped", 0) >= 1 and c.get("spoken_rejected", 0) >= 1)
    _no_motion(commands, hands, servo)
    assert proc.proc.poll() is None


def _settled(health, total, at_least: int, quiet_s: float = 4.0, timeout: float = 240.0) -> dict[str, int]:
    """Counters once ``total(counters)`` reached ``at_least`` and then stopped changing for
    ``quiet_s`` (chunks lost in transit by a flooding publisher are counted nowhere)."""
    deadline = time.monotonic() + timeout
    last, since = None, time.monotonic()
    while time.monotonic() < deadline:
        c = dict(health.messages[-1].counters) if health.messages else {}
        if total(c) != last:
            last, since = total(c), time.monotonic()
        elif last is not None and last >= at_least and time.monotonic() - since >= quiet_s:
            return c
        time.sleep(0.5)
    raise AssertionError(f"health never settled; last counters: {health.messages[-1].counters if health.messages else None}")


def _taken(c: dict[str, int]) -> int:
    return c.get("audio_chunks", 0) + c.get("audio_dropped", 0)


@pytest.mark.timeout(900)
def test_a_flood_of_chunks_is_bounded_and_moves_nothing(speech) -> None:
    proc, pub, commands, hands, servo, health = speech
    rss0 = _rss_kib(proc.proc.pid)
    # 3000 chunks of loud noise (60 s of audio) as fast as the publisher goes
    rng = np.random.default_rng(3)
    noise = (rng.standard_normal(320) * 8000).astype("<i2").tobytes()
    for i in range(3000):
        pub.put(AudioChunk(header=pub.header(), sample_rate=16000, start_sample=i * 320, samples=noise,
                           stream="flood"))
    c = _settled(health, _taken, 250)
    cuts = c.get("audio_dropped", 0) + c.get("audio_too_long", 0) + c.get("audio_gaps", 0)
    assert cuts >= 1, c  # 60 s of noise is cut (too long, or dropped chunks), never decoded whole
    assert proc.proc.poll() is None, proc.output()
    growth = _rss_kib(proc.proc.pid) - rss0
    assert growth < 64 << 10, f"the service grew by {growth} KiB over a flood"
    time.sleep(1.0)
    _no_motion(commands, hands, servo)


@pytest.mark.timeout(900)
def test_a_ten_minute_monologue_is_cut_in_bounded_memory_and_moves_nothing(speech, tmp_path) -> None:
    proc, pub, commands, hands, servo, health = speech
    rss0 = _rss_kib(proc.proc.pid)
    # speech without a pause for 10 minutes, 100 ms chunks, paced in bursts of 10 s of audio
    s = synthesize("move the right hand up and down and left and right and forward and back over and over",
                   tmp_path, lead_s=0, tail_s=0)
    one = s.pcm[:2 * s.speech_end_sample]
    total, sent, t0 = 600 * 16000, 0, time.monotonic()
    while sent < total:
        for k in range(0, len(one) - 3199, 3200):
            pub.put(AudioChunk(header=pub.header(), sample_rate=16000, start_sample=sent,
                               samples=one[k:k + 3200], stream="monologue"))
            sent += 1600
            if sent % (16000 * 10) < 1600:
                time.sleep(0.1)  # the subscriber's queue drains between bursts
    pub.put(AudioChunk(header=pub.header(), sample_rate=16000, start_sample=sent, samples=b"", stream="monologue",
                       end=True))
    c = _settled(health, _taken, sent // 1600 // 10)
    # what the recognizer thread could not keep up with was dropped and counted, the rest listened to
    assert c.get("audio_samples", 0) >= 10 * 16000 and _taken(c) >= sent // 1600 // 10, c
    assert c.get("audio_too_long", 0) + c.get("audio_gaps", 0) >= 1, c  # the monologue was cut, and counted
    assert proc.proc.poll() is None, proc.output()
    growth = _rss_kib(proc.proc.pid) - rss0
    assert growth < 64 << 10, f"the service grew by {growth} KiB over 10 minutes of speech"
    time.sleep(1.0)
    _no_motion(commands, hands, servo)
    print(f"monologue sent in {time.monotonic() - t0:.1f} s; counters {c}")
