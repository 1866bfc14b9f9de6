"""Contract tests of the sync service: a real process fed multirate, jittered streams generated
from a known trajectory over a real Zenoh bus, with bursts, duplicates, reordering and silence."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from kagami.protocol import (BodyKeypoints, Header, HeadPose, NudgeSpec, ServiceHealth, SpeechCommand, StopSpec,
                             TaskFrame)

W = 2 * math.pi * 0.5  # a 0.5 Hz hand motion


def hand(t: float) -> list[float]:
    return [0.3 + 0.1 * math.sin(W * t), 0.2 + 0.05 * math.cos(W * t), 1.0 + 0.05 * math.sin(2 * W * t)]


def hand_rate(t: float) -> list[float]:
    return [0.1 * W * math.cos(W * t), -0.05 * W * math.sin(W * t), 0.1 * W * math.cos(2 * W * t)]


def head(t: float) -> tuple[float, float]:
    return 0.3 * math.sin(W * t), 0.1 * math.cos(W * t)


class Feeder:
    """Publishes keypoints (~14 Hz) and head poses (~20 Hz) of the known trajectory, stamped at
    their capture time, with ±30 % interval jitter, bursts, duplicates and stale re-sends."""

    def __init__(self, bus, t0_ns: int, faults: bool = True, source: str = "feeder") -> None:
        self.kp = bus.publisher("human/keypoints", BodyKeypoints)
        self.hp = bus.publisher("human/head", HeadPose)
        self.t0 = t0_ns
        self.faults = faults
        self.source = source
        self.rng = np.random.default_rng(3)
        self.body_on = threading.Event()
        self.body_on.set()
        self.stop = threading.Event()
        self.sent_kp: list[BodyKeypoints] = []
        self.thread = threading.Thread(target=self.run, daemon=True)

    def _header(self, seq: int) -> Header:
        return Header(source=self.source, seq=seq, stamp_ns=time.monotonic_ns(), wall_ns=time.time_ns())

    def t(self, stamp_ns: int) -> float:
        return (stamp_ns - self.t0) / 1e9

    def run(self) -> None:
        next_kp = next_hp = time.monotonic()
        kseq = hseq = 0
        held: BodyKeypoints | None = None
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= next_kp and self.body_on.is_set():
                h = self._header(kseq)
                msg = BodyKeypoints(header=h, names=["right_wrist", "left_wrist"],
                                    points=[hand(self.t(h.stamp_ns)), [0.3, -0.2, 1.0]], confidence=[1.0, 0.8])
                self.sent_kp.append(msg)
                if self.faults and kseq % 10 == 3:
                    held = msg  # burst: delivered together with the next one
                else:
                    if held is not None:
                        self.kp.put(held)
                        held = None
                    self.kp.put(msg)
                    if self.faults and kseq % 5 == 1:
                        self.kp.put(msg)  # duplicate
                    if self.faults and kseq % 7 == 6 and kseq >= 2:
                        self.kp.put(self.sent_kp[-2])  # a stale message arriving late: out of order
                kseq += 1
                next_kp += (1 / 14) * (1 + 0.3 * self.rng.uniform(-1, 1))
            if now >= next_hp:
                h = self._header(hseq)
                pan, tilt = head(self.t(h.stamp_ns))
                self.hp.put(HeadPose(header=h, pan=pan, tilt=tilt))
                hseq += 1
                next_hp += (1 / 20) * (1 + 0.3 * self.rng.uniform(-1, 1))
            time.sleep(max(0.0, min(next_kp, next_hp) - time.monotonic()))

    def __enter__(self) -> Feeder:
        assert self.kp.wait_matched(10) and self.hp.wait_matched(10)
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(5)


@pytest.fixture
def sync(bus, start_service):
    frames = bus.collect("sync/frame", TaskFrame)
    health = bus.collect("health/sync", ServiceHealth)
    proc = start_service("sync", "--delay-s", "0.15")
    frames.wait_count(5, timeout=20)
    return proc, frames, health


def test_frames_follow_the_trajectory_at_a_steady_rate(bus, sync) -> None:
    proc, frames, health = sync
    t0 = time.monotonic_ns()
    with Feeder(bus, t0) as feeder:
        time.sleep(1.0)
        frames.clear()
        time.sleep(3.0)
        got = list(frames.messages)
    assert proc.proc.poll() is None, proc.output()
    # the output rate holds: 200 Hz nominal (header stamps), at least half the frames on a loaded machine
    stamps = np.array([f.header.stamp_ns for f in got]) / 1e9
    assert len(got) >= 300, len(got)
    assert float(np.median(np.diff(stamps))) == pytest.approx(0.005, abs=0.0005)
    # interpolated targets match the trajectory at the frame's target time
    valid = [f for f in got if f.body_valid and f.head_valid]
    assert len(valid) >= 0.95 * len(got)
    interp = [f for f in valid if not f.extrapolated]
    assert len(interp) >= 0.8 * len(valid)
    pos_err = vel_err = head_err = 0.0
    sent_seqs = {m.header.seq for m in feeder.sent_kp}
    for f in interp:
        t = feeder.t(f.target_ns)
        d = {x.name: x for x in f.descriptors}
        assert set(d) == {"right_wrist", "left_wrist"}
        pos_err = max(pos_err, float(np.abs(np.subtract(d["right_wrist"].position, hand(t))).max()))
        vel_err = max(vel_err, float(np.abs(np.subtract(d["right_wrist"].velocity, hand_rate(t))).max()))
        head_err = max(head_err, abs(f.head_pan - head(t)[0]), abs(f.head_tilt - head(t)[1]))
        assert d["left_wrist"].position == pytest.approx([0.3, -0.2, 1.0])
        assert d["left_wrist"].confidence == pytest.approx(0.8)
        # the origin is the trace of keypoints that were published
        assert f.header.origin is not None and f.header.origin.source == "feeder"
        assert f.header.origin.seq in sent_seqs
    print(f"frames={len(got)} interp={len(interp)} pos_err={pos_err:.5f} vel_err={vel_err:.4f} head_err={head_err:.5f}")
    assert pos_err < 0.005, pos_err
    assert vel_err < 0.08, vel_err
    assert head_err < 0.01, head_err
    # duplicates and reordered messages were dropped and counted
    h = health.wait_for(lambda m: m.counters.get("body_duplicate", 0) >= 3
                        and m.counters.get("body_out_of_order", 0) >= 1, timeout=10)
    assert h.counters["frames"] > 0


def test_silent_stream_is_marked_invalid_and_recovers(bus, sync) -> None:
    proc, frames, health = sync
    with Feeder(bus, time.monotonic_ns(), faults=False) as feeder:
        frames.wait_for(lambda f: f.body_valid and f.head_valid, timeout=10)
        feeder.body_on.clear()  # the keypoint stream goes silent, the head goes on
        t_silent = time.monotonic_ns()
        f = frames.wait_for(lambda f: not f.body_valid and f.header.stamp_ns > t_silent, timeout=10)
        assert f.head_valid and f.descriptors == []
        # it took about the body timeout (0.5 s) plus the target delay, not much more
        assert (f.header.stamp_ns - t_silent) / 1e9 < 2.0
        health.wait_for(lambda m: m.header.stamp_ns > t_silent and m.state == "degraded"
                        and m.message.startswith("no recent keypoints:"), timeout=10)
        t_back = time.monotonic_ns()
        feeder.body_on.set()
        frames.wait_for(lambda f: f.body_valid and f.header.stamp_ns > t_back, timeout=10)
        h = health.wait_for(lambda m: m.counters.get("body_resumed", 0) >= 1 and m.state == "ok", timeout=10)
    assert h.counters.get("frames_body_invalid", 0) > 0


def test_speech_nudges_accumulate_and_stop_clears_them(bus, sync) -> None:
    proc, frames, _ = sync
    pub = bus.publisher("speech/command", SpeechCommand)
    assert pub.wait_matched(10)
    nudge = NudgeSpec(descriptor="right_wrist", displacement=[0.0, 0.0, 0.02])
    first = SpeechCommand(header=pub.header(), text="move right hand up 2 cm", command=nudge)
    deadline = time.monotonic() + 10
    while not any(f.nudges for f in frames.messages):  # the first put may be lost: repeat the same message
        assert time.monotonic() < deadline
        pub.put(first)
        time.sleep(0.2)
    pub.put(first)  # a duplicate: must not add again
    pub.put(SpeechCommand(header=pub.header(), text="again", command=nudge))
    f = frames.wait_for(lambda f: f.nudges and f.nudges[0].offset[2] > 0.0399, timeout=10)
    assert f.selected == "right_wrist" and f.nudges[0].descriptor == "right_wrist"
    time.sleep(0.5)
    assert max(f.nudges[0].offset[2] for f in frames.messages if f.nudges) == pytest.approx(0.04)
    t_stop = time.monotonic_ns()
    pub.put(SpeechCommand(header=pub.header(), text="stop", command=StopSpec()))
    f = frames.wait_for(lambda f: f.header.stamp_ns > t_stop and not f.nudges, timeout=10)
    assert f.selected is None


def test_malformed_inputs_are_counted_and_frames_go_on(bus, sync) -> None:
    proc, frames, health = sync
    bus.put_raw("human/keypoints", b"{garbage")
    bus.put_raw("human/keypoints", b'{"header": {"source": "x", "seq": 0, "stamp_ns": 1, "wall_ns": 1}, '
                                   b'"names": ["a"], "points": [[1.0, 2.0]], "confidence": [1.0]}')
    bus.put_raw("human/head", b'{"header": {"source": "x", "seq": 0, "stamp_ns": 1, "wall_ns": 1}, "pan": 1e999, "tilt": 0}')
    bus.put_raw("speech/command", b"[]")
    h = health.wait_for(lambda m: m.counters.get("decode_errors", 0) >= 4, timeout=10)
    assert h.counters.get("decode_errors:human/keypoints", 0) >= 2
    n = len(frames.messages)
    frames.wait_count(n + 50, timeout=10)
    assert proc.proc.poll() is None


def test_bad_option_exits_with_a_clear_message(bus, start_service) -> None:
    proc = start_service("sync", "--rate-hz", "0", wait=False)
    assert proc.proc.wait(30) == 2
    assert "rate-hz must be positive" in proc.output()


def test_restarted_publisher_is_followed(bus, sync) -> None:
    proc, frames, health = sync
    t0 = time.monotonic_ns()
    with Feeder(bus, t0, faults=False, source="perception-a"):
        frames.wait_for(lambda f: f.header.origin is not None and f.header.origin.source == "perception-a", timeout=10)
    # a new publisher (restarted perception: new id, sequence from 0) takes over at once
    with Feeder(bus, t0, faults=False, source="perception-b"):
        f = frames.wait_for(lambda f: f.header.origin is not None and f.header.origin.source == "perception-b",
                            timeout=10)
        assert f.body_valid
    h = health.wait_for(lambda m: m.counters.get("body_restart", 0) >= 1, timeout=10)
    assert h.counters.get("body_out_of_order", 0) == 0


def test_servo_stop_from_the_console_clears_nudges(bus, sync) -> None:
    """An e-stop sent straight to the servo (console button, not speech) also clears the nudges."""
    from kagami.protocol import ServoCommand

    _, frames, _ = sync
    speech = bus.publisher("speech/command", SpeechCommand)
    servo = bus.publisher("servo/command", ServoCommand)
    assert speech.wait_matched(10) and servo.wait_matched(10)
    nudge = SpeechCommand(header=speech.header(), text="move right hand up 2 cm",
                          command=NudgeSpec(descriptor="right_wrist", displacement=[0.0, 0.0, 0.02]))
    deadline = time.monotonic() + 10
    while not any(f.nudges for f in frames.messages):
        assert time.monotonic() < deadline
        speech.put(nudge)
        time.sleep(0.2)
    t_stop = time.monotonic_ns()
    deadline = time.monotonic() + 10
    while True:  # repeat until seen: a put may be lost on a loaded machine
        servo.put(ServoCommand(header=servo.header(), action="estop", reason="console button"))
        try:
            f = frames.wait_for(lambda f: f.header.stamp_ns > t_stop and not f.nudges, timeout=1.0)
            break
        except TimeoutError:
            assert time.monotonic() < deadline, "nudges not cleared by the servo e-stop"
    assert f.selected is None
