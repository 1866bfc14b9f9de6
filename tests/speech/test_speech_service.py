"""Contract tests of the speech service: a real process on a real Zenoh bus (loopback)."""

from __future__ import annotations

import time

import pytest

from kagami.protocol import (EStopSpec, Header, HandCommand, HandCommandSpec, NudgeSpec, RejectionSpec,
                             ServiceHealth, ServoCommand, SpeechCommand, Utterance)


@pytest.fixture
def speech(bus, start_service):
    """The running service plus collectors of its three outputs and a warmed-up utterance publisher."""
    commands = bus.collect("speech/command", SpeechCommand)
    hands = bus.collect("hands/command", HandCommand)
    servo = bus.collect("servo/command", ServoCommand)
    health = bus.collect("health/speech", ServiceHealth)
    proc = start_service("speech")
    pub = bus.publisher("speech/utterance", Utterance)
    assert pub.wait_matched(10)
    # a put right after the remote subscriber appears may be lost: warm up with a harmless rejection
    deadline = time.monotonic() + 20
    while not any(c.text == "warm up" for c in commands.messages):
        assert time.monotonic() < deadline, proc.output()
        pub.put(Utterance(header=pub.header(), text="warm up"))
        time.sleep(0.2)
    time.sleep(0.3)
    commands.clear()

    def say(text: str, **kw) -> Utterance:
        u = Utterance(header=kw.pop("header", None) or pub.header(), text=text, **kw)
        pub.put(u)
        return u

    return proc, say, commands, hands, servo, health, pub


def _reply(commands, u: Utterance, timeout: float = 10.0) -> SpeechCommand:
    return commands.wait_for(lambda c: c.header.origin == u.header.trace(), timeout)


def test_nudge_is_published_with_origin_and_not_routed(speech) -> None:
    proc, say, commands, hands, servo, _, _ = speech
    u = say("Move the right hand up 5 centimetres, please")
    c = _reply(commands, u)
    assert isinstance(c.command, NudgeSpec)
    assert c.command.descriptor == "right_wrist"
    assert c.command.displacement == pytest.approx([0.0, 0.0, 0.05])
    assert c.text == u.text and "up 5.0 cm" in c.describe
    again = _reply(commands, say("again"))
    assert again.command == c.command
    time.sleep(0.3)
    assert not hands.messages and not servo.messages


def test_hand_commands_go_to_the_servo_hand_interface(speech) -> None:
    _, say, commands, hands, servo, _, _ = speech
    u = say("open left hand")
    c = _reply(commands, u)
    assert c.command == HandCommandSpec(side="left", action="open")
    h = hands.wait_for(lambda m: m.header.origin == u.header.trace())
    assert (h.side, h.action) == ("left", "open")
    u2 = say("close both hands")
    h2 = hands.wait_for(lambda m: m.header.origin == u2.header.trace())
    assert (h2.side, h2.action) == ("both", "close")
    assert not servo.messages


@pytest.mark.parametrize(("text", "action"), [("emergency stop", "estop"), ("stop", "stop"), ("resume", "resume"),
                                              ("reset", "reset"), ("please stop moving the left hand", "stop")])
def test_mode_commands_go_to_the_servo(speech, text: str, action: str) -> None:
    _, say, commands, _, servo, _, _ = speech
    u = say(text)
    s = servo.wait_for(lambda m: m.header.origin == u.header.trace())
    assert s.action == action and text in s.reason
    c = _reply(commands, u)
    if action == "estop":
        assert isinstance(c.command, EStopSpec)


def test_rejection_is_published_with_reason_and_suggestions(speech) -> None:
    _, say, commands, hands, servo, _, _ = speech
    c = _reply(commands, say("fly to the moon"))
    assert isinstance(c.command, RejectionSpec)
    assert "'fly'" in c.command.reason and c.command.suggestions
    c2 = _reply(commands, say("move right hand up 5"))
    assert isinstance(c2.command, RejectionSpec) and "unit" in c2.command.reason
    time.sleep(0.3)
    assert not hands.messages and not servo.messages


def test_duplicate_and_stale_utterances(speech) -> None:
    _, say, commands, _, _, health, pub = speech
    u = say("move left hand forward 1 cm")
    _reply(commands, u)
    pub.put(u)  # the very same message again: must not act twice
    marker = say("move left hand back 1 cm")
    _reply(commands, marker)
    assert sum(1 for c in commands.messages if c.header.origin == u.header.trace()) == 1
    h = pub.header()
    old = Header(source=h.source, seq=h.seq, stamp_ns=h.stamp_ns, wall_ns=h.wall_ns - 60_000_000_000)
    c = _reply(commands, say("move left hand up 1 cm", header=old))
    assert isinstance(c.command, RejectionSpec) and "stale" in c.command.reason
    hm = health.wait_for(lambda m: m.counters.get("duplicate_utterances", 0) >= 1
                         and m.counters.get("stale_utterances", 0) >= 1, timeout=10)
    assert hm.state == "ok"


def test_malformed_input_is_counted_and_survived(bus, speech) -> None:
    proc, say, commands, _, _, health, _ = speech
    bus.put_raw("speech/utterance", b"{not json")
    bus.put_raw("speech/utterance", b'{"header": 1, "text": "stop"}')
    c = _reply(commands, say("raise the right hand"))
    assert isinstance(c.command, NudgeSpec)
    hm = health.wait_for(lambda m: m.counters.get("decode_errors", 0) >= 2, timeout=10)
    assert hm.counters.get("decode_errors:speech/utterance", 0) >= 2
    assert proc.proc.poll() is None


def test_bad_grammar_file_exits_with_a_clear_message(bus, start_service, tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[limits]\nmax_step_m = 0.1\n")
    proc = start_service("speech", "--grammar", str(bad), wait=False)
    code = proc.proc.wait(30)
    assert code == 2
    assert "bad.toml" in proc.output() and "missing section" in proc.output()
