"""Speech and sync together: an utterance becomes a nudge in the task frames (two real
processes on one Zenoh bus)."""

from __future__ import annotations

import time

import pytest

from kagami.protocol import SpeechCommand, TaskFrame, Utterance


def test_utterance_nudges_the_task_frame_and_stop_clears_it(bus, start_service) -> None:
    frames = bus.collect("sync/frame", TaskFrame)
    commands = bus.collect("speech/command", SpeechCommand)
    start_service("sync", "--nudge-ramp-s", "0.1")
    start_service("speech")
    frames.wait_count(5, timeout=20)
    pub = bus.publisher("speech/utterance", Utterance)
    assert pub.wait_matched(10)
    deadline = time.monotonic() + 20
    while not commands.messages:  # the first puts may be lost while the peers link up
        assert time.monotonic() < deadline, "speech never answered"
        pub.put(Utterance(header=pub.header(), text="hello"))
        time.sleep(0.3)
    pub.put(Utterance(header=pub.header(), text="move the left hand up 3 cm"))
    f = frames.wait_for(lambda f: bool(f.nudges) and abs(f.nudges[0].offset[2] - 0.03) < 1e-9, timeout=20)
    assert f.selected == "left_wrist" and f.nudges[0].descriptor == "left_wrist"
    assert f.nudges[0].offset == pytest.approx([0.0, 0.0, 0.03])
    pub.put(Utterance(header=pub.header(), text="again"))
    frames.wait_for(lambda f: bool(f.nudges) and abs(f.nudges[0].offset[2] - 0.06) < 1e-9, timeout=20)
    t_stop = time.monotonic_ns()
    pub.put(Utterance(header=pub.header(), text="stop"))
    f = frames.wait_for(lambda f: f.header.stamp_ns > t_stop and not f.nudges, timeout=20)
    assert f.selected is None
