"""Contract tests of the servo process over Zenoh: start-up checks, bad input counted without
crashing, hand pass-through, e-stop latch, stop/resume, status publication."""

from __future__ import annotations

import time

import numpy as np

from kagami.protocol import (HandCommand, JointCommand, JointReference, ServiceHealth, ServoCommand, ServoStatus,
                             encode)

SERVO = ("--state-timeout-s", "1.0", "--ref-timeout-s", "0.5")


def test_servo_refuses_to_start_without_unit_parameters(bus, start_service, tmp_path):
    p = start_service("servo", "--unit-params", str(tmp_path / "missing.json"), wait=False)
    p.proc.wait(60)
    assert p.proc.returncode == 2
    assert "kagami servo identify" in p.output()


def test_profile_defaults_from_the_robot_namespace(bus, start_service):
    """``--robot g1`` alone loads the g1 profile (and so looks for g1's unit parameters, not shipped)."""
    p = start_service("servo", "--robot", "g1", wait=False)
    p.proc.wait(60)
    assert p.proc.returncode == 2
    assert "params/g1.json" in p.output()


def test_without_robot_state_servo_publishes_no_commands(bus, start_service):
    commands = bus.collect("robot/command", JointCommand)
    status = bus.collect("servo/status", ServoStatus)
    start_service("servo")
    first = status.wait_for(lambda m: True, 15)
    assert first.mode == "halted" and first.reason == "waiting for robot state"
    time.sleep(0.5)
    assert commands.messages == []


def _cmd(bus):  # noqa: ANN001
    pub = bus.publisher("servo/command", ServoCommand)
    assert pub.wait_matched(10)
    return lambda action: pub.put(ServoCommand(header=pub.header(), action=action, reason="test"))


def test_bad_input_is_counted_and_the_loop_keeps_running(bus, start_service, references, talos):
    start_service("sim")
    health = bus.collect("health/servo", ServiceHealth)
    status = bus.collect("servo/status", ServoStatus)
    commands = bus.collect("robot/command", JointCommand)
    start_service("servo", *SERVO)
    references()
    status.wait_for(lambda m: m.mode == "tracking", 15)
    names = list(talos.names)
    bad = bus.publisher("retarget/reference", JointReference)
    assert bad.wait_matched(10)
    q = [0.0] * len(names)

    def send_bad() -> None:
        for suffix in ("retarget/reference", "robot/state", "servo/command", "hands/command"):
            bus.put_raw(suffix, b"\x00garbage")
        bad.put(JointReference(header=bad.header(), names=[*names[:-1], "no_such_joint"], q=q, qd=q, qdd=q))
        bad.put(JointReference(header=bad.header(), names=names[:5], q=q[:5], qd=q[:5], qdd=q[:5]))
        # a NaN cannot even be encoded by the protocol; send it raw
        raw = encode(JointReference(header=bad.header(), names=names, q=q, qd=q, qdd=q)).replace(b"0.0", b"NaN", 1)
        bus.put_raw("retarget/reference", raw)

    def counted(m: ServiceHealth) -> bool:
        c = m.counters
        return (c.get("decode_errors", 0) >= 4 and c.get("references_rejected", 0) >= 2
                and c.get("decode_errors:robot/state", 0) >= 1)

    # sent again until counted (one CI run saw a burst not counted within 10 s: 11 health messages
    # came, none with the counts); every round counts, so the thresholds are the first round's
    h = None
    for _ in range(6):
        send_bad()
        try:
            h = health.wait_for(counted, 5)
            break
        except TimeoutError:
            continue
    assert h is not None, f"bad input never counted; last health: {health.messages[-1].counters if health.messages else None}"
    # still commanding: counted over 1 s of the servo's own stamps (~200 expected; delivery to this
    # process may lag on a loaded machine, and a loaded 2-core machine cost the servo up to 60 % of
    # its ticks at times, issue 14; the window closes when a later command has arrived)
    t0 = time.monotonic_ns()
    commands.wait_for(lambda m: m.header.stamp_ns > t0 + 1_000_000_000, 15)
    assert sum(1 for m in list(commands.messages) if t0 < m.header.stamp_ns <= t0 + 1_000_000_000) > 40
    assert status.messages[-1].mode == "tracking"


def test_hand_commands_pass_straight_to_the_robot(bus, start_service):
    hands = bus.collect("robot/hands", HandCommand)
    start_service("servo")
    pub = bus.publisher("hands/command", HandCommand)
    assert pub.wait_matched(10)
    time.sleep(0.3)
    sent = HandCommand(header=pub.header(), side="left", action="close", closure=0.7)
    pub.put(sent)
    got = hands.wait_for(lambda m: True, 10)
    assert (got.side, got.action, got.closure) == ("left", "close", 0.7)
    assert got.header.origin is not None and got.header.origin.seq == sent.header.seq


def test_estop_latches_until_reset_and_stop_resume(bus, start_service, references, talos):
    start_service("sim")
    status = bus.collect("servo/status", ServoStatus)
    commands = bus.collect("robot/command", JointCommand)
    start_service("servo", *SERVO)
    references()
    status.wait_for(lambda m: m.mode == "tracking", 15)
    send = _cmd(bus)
    send("estop")
    e = status.wait_for(lambda m: m.mode == "estop", 5)
    time.sleep(0.3)
    held = [c for c in commands.messages if c.header.stamp_ns > e.header.stamp_ns + 20_000_000]
    assert len(held) > 10
    pos = np.array([c.position for c in held])
    assert np.ptp(pos, axis=0).max() == 0.0  # the latched posture, unchanged
    assert all(c.velocity is not None and not any(c.velocity) for c in held)
    send("resume")
    send("stop")
    time.sleep(0.5)
    assert status.messages[-1].mode == "estop"  # latched: resume and stop do nothing
    send("reset")
    r = status.wait_for(lambda m: m.mode == "halted" and m.header.stamp_ns > e.header.stamp_ns, 5)
    assert "reset" in r.reason
    time.sleep(0.3)
    assert status.messages[-1].mode == "halted"  # reset does not resume
    send("resume")
    status.wait_for(lambda m: m.mode == "tracking" and m.header.stamp_ns > r.header.stamp_ns, 5)
    send("stop")
    s = status.wait_for(lambda m: m.mode == "halted" and m.reason == "stop command"
                        and m.header.stamp_ns > r.header.stamp_ns, 5)
    # status at 10 Hz plus one per mode change: counted over 2 s of the servo's own stamps (delivery
    # may lag on a loaded machine; the window closes when a later status has arrived)
    t0 = s.header.stamp_ns
    t1 = t0 + 2_000_000_000
    status.wait_for(lambda m: m.header.stamp_ns > t1, 15)
    recent = [m for m in status.messages if t0 < m.header.stamp_ns <= t1]
    # never more than 10 Hz plus the mode changes; a stall of the servo re-aligns the schedule (no
    # burst), so a loaded machine's stalls cost statuses
    assert 10 <= len(recent) <= 25, len(recent)
    assert recent[-1].loop is not None and recent[-1].loop.rate_hz == 200.0
