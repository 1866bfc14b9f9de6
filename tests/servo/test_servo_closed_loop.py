"""Closed loop with the real sim process (MuJoCo, position control units) and the real servo
process over Zenoh: tracking, push detection, floating vs tracking compliance, resume without a
jump, and a killed reference source halting the servo."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from kagami.protocol import (ContactReport, ExternalWrench, JointCommand, JointReference, JointState, ServoCommand,
                             ServoStatus)
from kagami.servo.staleness import STALE_WALL_MARGIN_S

from .conftest import Sine, hand_position, state_q  # noqa: TID252

HERE = Path(__file__).resolve().parent
SERVO = ("--state-timeout-s", "1.0", "--ref-timeout-s", "0.5")
"""A loaded 2-core test machine can stall the sim or the test's reference thread for more than the
100 ms defaults (which would halt); the halt test below too (the default's exact timing is
test_servo_tick's)."""
PUSH = [40.0, 0.0, 0.0]  # N, forward on the left hand (a person pushing the arm away)
PUSH_S = 0.3


def _mode(status, mode: str, timeout: float = 10.0) -> ServoStatus:  # noqa: ANN001
    return status.wait_for(lambda m: m.mode == mode, timeout)


def _push_and_measure(bus, talos, states, wrench_pub, seconds: float = 1.2,  # noqa: ANN001
                      push_s: float = PUSH_S) -> tuple[float, int]:
    """Push the left hand; returns (peak hand displacement in m, publish time ns of the push)."""
    before = hand_position(talos, state_q(states.messages[-1], talos.names))
    n0 = len(states.messages)
    t_push = time.monotonic_ns()
    wrench_pub.put(ExternalWrench(header=wrench_pub.header(), body="arm_left_7_link", force=PUSH, duration_s=push_s))
    time.sleep(seconds)
    peak = max(float(np.linalg.norm(hand_position(talos, state_q(m, talos.names)) - before))
               for m in states.messages[n0:])
    return peak, t_push


def test_tracking_push_floating_resume(bus, start_service, references, talos):
    names = list(talos.names)
    elbow, shoulder = names.index("arm_left_4_joint"), names.index("arm_left_1_joint")
    start_service("sim")
    status = bus.collect("servo/status", ServoStatus)
    states = bus.collect("robot/state", JointState)
    contacts = bus.collect("sim/contacts", ContactReport)
    commands = bus.collect("robot/command", JointCommand)
    start_service("servo", *SERVO)
    wrench = bus.publisher("sim/wrench", ExternalWrench)
    assert wrench.wait_matched(10)
    refs = references(Sine({elbow: 0.3, shoulder: 0.2}, omega=np.pi))
    _mode(status, "tracking")

    # --- a sinusoid is tracked within a bound (after the 1 s start blend). The error is the
    # servo's own |q_r - q| (max over joints) of the reference it is tracking, 10 times a second;
    # the bound is on its median because a loaded test machine stalls processes now and then (the
    # benchmark reports the unloaded numbers).
    time.sleep(1.5)
    n0 = len(status.messages)
    time.sleep(3.0)
    window = status.messages[n0:]
    transitions = [(m.mode, m.reason, round(a.residual, 2)) for a, m in zip(status.messages, status.messages[1:])
                   if a.mode != m.mode]
    assert all(m.mode == "tracking" for m in window), transitions
    errs = np.array([m.tracking_error_max for m in window])
    assert len(errs) >= 10
    p50, p90 = np.percentile(errs, [50, 90])
    print(f"\nTRACK err_rad_p50={p50:.4f} p90={p90:.4f} max={errs.max():.4f} (0.3 rad at 0.5 Hz)")
    assert p50 < 0.1, f"tracking error p50 {p50:.3f} p90 {p90:.3f} rad"
    # the loop ran through the window (how close to 200 Hz is bench/servo.py's number: a loaded 2-core
    # machine cost the servo 60 % of its ticks at times, issue 14)
    assert window[-1].loop is not None and window[-1].loop.ticks > 100

    # --- a push is detected within a bounded number of ticks; floating lets the arm move away
    n_status = len(status.messages)
    peak_float, t_push = _push_and_measure(bus, talos, states, wrench)
    floating = [m for m in status.messages[n_status:] if m.mode == "floating"]
    assert floating, f"push not detected; residuals {[round(m.residual, 2) for m in status.messages[n_status:]]}"
    sent_ticks = (floating[0].header.stamp_ns - t_push) / 5e6
    truth = [c for c in contacts.messages if c.applied and c.header.stamp_ns >= t_push]
    assert truth, "sim ground truth never showed the push"
    detect_ticks = (floating[0].header.stamp_ns - truth[0].header.stamp_ns) / 5e6
    # ground truth (sim/contacts) comes at 20 Hz, so it shows the push up to 10 ticks after it began
    assert detect_ticks <= 30, f"detected {detect_ticks:.1f} ticks after the sim reported the push"
    assert floating[0].reason.startswith("contact detected")
    assert peak_float > 0.05, f"floating hand moved only {peak_float * 1000:.1f} mm"
    print(f"\nFLOATING detect_ticks_after_truth={detect_ticks:.1f} after_push_sent={sent_ticks:.1f} "
          f"reason={floating[0].reason!r} "
          f"hand_disp_mm={peak_float * 1000:.1f} force_N={np.linalg.norm(PUSH):.0f}")

    # --- stays floating (no tracking) until an explicit resume, once the contact is gone
    time.sleep(0.5)
    assert status.messages[-1].mode == "floating"
    status.wait_for(lambda m: m.header.stamp_ns > time.monotonic_ns() - 200_000_000 and not m.contact, 5)
    cmd = bus.publisher("servo/command", ServoCommand)
    assert cmd.wait_matched(10)
    n_cmd = len(commands.messages)
    q_before = state_q(states.messages[-1], names)
    cmd.put(ServoCommand(header=cmd.header(), action="resume", reason="test"))
    try:
        st = status.wait_for(lambda m: m.mode == "tracking" and m.reason == "resumed from floating", 5)
    except TimeoutError:
        raise AssertionError(f"resume failed: {status.messages[-1]}") from None
    time.sleep(1.5)
    # resume blends from the current posture: no jump in the commands or the motion
    after = [m for m in commands.messages[n_cmd:] if m.header.stamp_ns >= st.header.stamp_ns - 10_000_000]
    first = np.asarray(after[0].position)
    assert np.max(np.abs(first - q_before)) < 0.1, "first command after resume jumps"
    resumed = [m for m in states.messages if m.header.stamp_ns >= st.header.stamp_ns]
    qd = np.abs(np.array([[m.qd[m.names.index(n)] for n in names] for m in resumed]))
    pre = [m for m in states.messages if st.header.stamp_ns - 100_000_000 <= m.header.stamp_ns < st.header.stamp_ns]
    qd_pre = max(max(abs(v) for v in m.qd) for m in pre) if pre else 0.0
    # no velocity step at resume, and never faster than the min-jerk blend (peak 1.875 Δq / T) plus
    # the reference's own speed
    early = qd[: max(1, len(qd) // 60)]  # first ~20 ms
    assert early.max() < qd_pre + 0.3, f"velocity step at resume: {early.max():.2f} rad/s (before {qd_pre:.2f})"
    gap = float(np.max(np.abs(talos.q_reference - q_before))) + 0.3
    bound = 1.875 * gap / 1.0 + 0.3 * np.pi + 0.3
    assert qd.max() < bound, f"joint speed {qd.max():.2f} rad/s after resume (bound {bound:.2f})"
    back = status.wait_for(lambda m: m.header.stamp_ns > st.header.stamp_ns + 1_200_000_000, 5)
    assert back.mode == "tracking" and back.tracking_error_max < 0.2  # the blend joined the reference
    print(f"RESUME first_cmd_offset_rad={np.max(np.abs(first - q_before)):.3f} peak_speed_rad_s={qd.max():.2f} "
          f"posture_gap_rad={gap - 0.3:.2f}")


def test_push_moves_hand_further_floating_than_tracking(bus, start_service, references, talos):
    start_service("sim")
    states = bus.collect("robot/state", JointState)
    status = bus.collect("servo/status", ServoStatus)
    wrench = bus.publisher("sim/wrench", ExternalWrench)
    assert wrench.wait_matched(10)
    stiff = start_service("servo", *SERVO, "--contact-threshold", "1e9", "--contact-release", "1e8", service_id="servo-t")
    references()
    _mode(status, "tracking")
    time.sleep(1.5)
    n = len(status.messages)
    peak_track, _ = _push_and_measure(bus, talos, states, wrench, 1.5, 0.6)
    r_track = max(m.residual for m in status.messages[n:])
    assert status.messages[-1].mode == "tracking"
    stiff.stop()
    status.clear()
    start_service("servo", *SERVO)
    _mode(status, "tracking")
    time.sleep(2.0)
    n = len(status.messages)
    peak_float, _ = _push_and_measure(bus, talos, states, wrench, 1.5, 0.6)
    r_float = max(m.residual for m in status.messages[n:])
    assert any(m.mode == "floating" for m in status.messages)
    print(f"\nPUSH hand_disp_tracking_mm={peak_track * 1000:.1f} hand_disp_floating_mm={peak_float * 1000:.1f} "
          f"force_N={np.linalg.norm(PUSH):.0f} peak_residual_Nm_tracking={r_track:.1f} floating={r_float:.1f}")
    assert peak_float > 2.0 * peak_track


def test_killed_reference_source_halts(bus, start_service, talos):
    start_service("sim")
    status = bus.collect("servo/status", ServoStatus)
    start_service("servo", *SERVO)  # a reference source stalled by load must not halt the servo before the kill
    refs = bus.collect("retarget/reference", JointReference)
    proc = subprocess.Popen([sys.executable, str(HERE / "ref_source.py"), *bus.client_args()],
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        bus.wait_alive("refsource", timeout=30)
        _mode(status, "tracking", 15)
        time.sleep(1.0)
        if status.messages[-1].mode != "tracking":  # load stalled the source: resume first
            cmd = bus.publisher("servo/command", ServoCommand)
            assert cmd.wait_matched(10)
            cmd.put(ServoCommand(header=cmd.header(), action="resume"))
            _mode(status, "tracking", 5)
        t_kill = time.monotonic_ns()
        proc.send_signal(signal.SIGKILL)
        halted = status.wait_for(lambda m: m.mode == "halted" and m.header.stamp_ns > t_kill, 5)
        assert halted.reason == "reference stale"
        last = max(m.header.stamp_ns for m in refs.messages if m.header.stamp_ns <= halted.header.stamp_ns)
        delay = (halted.header.stamp_ns - last) / 1e9
        print(f"\nHALT after_last_reference_ms={delay * 1000:.0f} after_kill_ms={(halted.header.stamp_ns - t_kill) / 1e6:.0f}")
        # the timeout (from the last reference the servo got) plus a few ticks while the servo ticks (the
        # exact timing: test_servo_tick); a loaded machine may stall the servo itself: the wall margin bounds it
        assert delay < float(SERVO[3]) + STALE_WALL_MARGIN_S + 0.05
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(5)
