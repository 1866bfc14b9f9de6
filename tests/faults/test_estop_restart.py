"""A latched e-stop or stop survives a SIGKILL and restart of the servo (issue 18): real sim, real
servo processes, the test plays retarget. The restarted servo starts latched, commands a hold at
the robot's posture (no motion), ignores fresh references and auto-start, and only the operator's
reset/resume releases it; a servo restarted after a crash without a latch starts halted too, and a
clean restart auto-starts as before."""

from __future__ import annotations

import signal
import time

import numpy as np

from kagami.protocol import JointCommand, JointState, ServiceHealth, ServoCommand, ServoStatus
from support.references import Sine

SERVO = ("--state-timeout-s", "1.0", "--ref-timeout-s", "0.5")
STILL_RAD = 0.04
"""The robot's joints move less than this while the restarted servo holds: the position hold's
own compliance under gravity (the sim's units sag up to ~0.015 rad, a wrist) — far below the
reference's swing (``_wave``), so tracking would show."""
SWING_RAD = 0.3


def _wave(talos) -> Sine:  # noqa: ANN001
    """References swinging the left elbow ±0.3 rad: a servo that tracks moves the robot."""
    return Sine({list(talos.names).index("arm_left_4_joint"): SWING_RAD}, omega=2.0)


def _commander(bus):  # noqa: ANN001
    pub = bus.publisher("servo/command", ServoCommand)

    def send(action: str) -> None:
        assert pub.wait_matched(30)
        pub.put(ServoCommand(header=pub.header(), action=action, reason="fault test"))
    return send


def _restart(bus, start_service, servo, *, sig: int = signal.SIGKILL):  # noqa: ANN001
    servo.signal(sig)
    servo.proc.wait(15)
    bus.wait_alive("servo", False, 30)
    return start_service("servo", *SERVO, timeout=60)


def _holds_still(bus, status, seconds: float = 2.0) -> list[JointState]:  # noqa: ANN001
    """Collect the robot state for ``seconds`` after the new servo's first ticks; return it."""
    states = bus.collect("robot/state", JointState)
    status.wait_for(lambda m: m.reason != "waiting for robot state", 30)
    time.sleep(seconds)
    return list(states.messages)


def _spread(states: list[JointState]) -> float:
    q = np.array([s.q for s in states])
    return float(np.max(q.max(axis=0) - q.min(axis=0)))


def test_estop_survives_sigkill_and_restart(bus, start_service, references, talos):
    start_service("sim")
    status = bus.collect("servo/status", ServoStatus)
    servo = start_service("servo", *SERVO, timeout=60)
    command = _commander(bus)
    references(_wave(talos))
    status.wait_for(lambda m: m.mode == "tracking", 60)
    command("estop")
    status.wait_for(lambda m: m.mode == "estop", 10)
    status.clear()
    servo = _restart(bus, start_service, servo)
    commands = bus.collect("robot/command", JointCommand)
    states = _holds_still(bus, status)
    seen = list(status.messages)
    assert seen and all(m.mode == "estop" for m in seen), [(m.mode, m.reason) for m in seen]
    assert _spread(states) < STILL_RAD
    # the restarted servo commands one posture (a hold), the one the robot has
    pos = np.array([c.position for c in commands.messages])
    assert len(pos) > 10 and float(np.max(pos.max(axis=0) - pos.min(axis=0))) < 1e-9
    command("resume")  # refused: the e-stop needs a reset first
    time.sleep(1.0)
    assert status.messages[-1].mode == "estop"
    command("reset")
    status.wait_for(lambda m: m.mode == "halted", 10)
    time.sleep(1.0)  # fresh references stream: still no auto-start
    assert status.messages[-1].mode == "halted"
    command("resume")
    status.wait_for(lambda m: m.mode == "tracking", 15)
    health = bus.collect("health/servo", ServiceHealth)
    h = health.wait_for(lambda m: True, 15)
    assert h.counters.get("state_file_errors", 0) == 0
    assert (bus.state_dir / "servo-talos-servo.json").is_file()


def test_stop_and_crash_restart_halted_and_a_clean_restart_auto_starts(bus, start_service, references, talos):
    start_service("sim")
    status = bus.collect("servo/status", ServoStatus)
    servo = start_service("servo", *SERVO, timeout=60)
    command = _commander(bus)
    references(_wave(talos))
    status.wait_for(lambda m: m.mode == "tracking", 60)
    # a stop, then SIGKILL: halted after the restart, resume needed
    command("stop")
    status.wait_for(lambda m: m.mode == "halted" and m.reason == "stop command", 10)
    status.clear()
    servo = _restart(bus, start_service, servo)
    states = _holds_still(bus, status)
    assert all(m.mode == "halted" for m in status.messages)
    assert status.messages[-1].reason == "stopped before restart: resume needed"
    assert _spread(states) < STILL_RAD
    command("resume")
    status.wait_for(lambda m: m.mode == "tracking", 15)
    # tracking, no latch, SIGKILL: a crash restart is halted too
    status.clear()
    servo = _restart(bus, start_service, servo)
    _holds_still(bus, status)
    assert all(m.mode == "halted" for m in status.messages)
    assert status.messages[-1].reason == "restarted after a crash: resume needed"
    command("resume")
    status.wait_for(lambda m: m.mode == "tracking", 15)
    # tracking, a clean stop (SIGTERM) and start: auto-starts as a first start does
    status.clear()
    servo = _restart(bus, start_service, servo, sig=signal.SIGTERM)
    assert servo.proc.poll() is None
    status.wait_for(lambda m: m.mode == "tracking" and m.reason == "started on fresh references", 60)
