"""Contract tests: the sim service as a real process on a real Zenoh bus (loopback)."""

from __future__ import annotations

import time

import msgspec
import pytest

from kagami.protocol import ContactReport, ExternalWrench, HandCommand, JointCommand, JointState, ServiceHealth

pytestmark = pytest.mark.timeout(120)

ELBOW = "arm_left_4_joint"
PAN = "head_2_joint"


def _q(state: JointState, name: str) -> float:
    return state.q[state.names.index(name)]


def _counter(health: ServiceHealth, name: str) -> int:
    return health.counters.get(name, 0)


@pytest.fixture
def sim(bus, start_service):
    """A paced sim (real time) with a long command timeout, plus collectors for its outputs."""
    def start(*args: str):
        state = bus.collect("robot/state", JointState)
        health = bus.collect("health/sim", ServiceHealth)
        contacts = bus.collect("sim/contacts", ContactReport)
        proc = start_service("sim", *args, timeout=60)
        state.wait_count(1, timeout=30)
        return proc, state, health, contacts
    return start


def _send(pub, msg_factory, times: int = 3, gap: float = 0.05) -> None:
    """Publish a few times (the first put after matching may be lost)."""
    assert pub.wait_matched(10)
    for _ in range(times):
        pub.put(msg_factory())
        time.sleep(gap)


def test_state_stream_and_position_command_is_reached(bus, sim):
    proc, state, health, _ = sim("--command-timeout-s", "5")
    first = state.messages[0]
    assert ELBOW in first.names and len(first.q) == len(first.qd) == len(first.tau) == len(first.names)
    cmd = bus.publisher("robot/command", JointCommand)
    _send(cmd, lambda: JointCommand(header=cmd.header(), names=[ELBOW, PAN], position=[-1.2, 0.3]))
    reached = state.wait_for(lambda s: abs(_q(s, ELBOW) + 1.2) < 0.03 and abs(_q(s, PAN) - 0.3) < 0.01,
                             timeout=20)
    assert reached.header.origin is not None  # traced back to the command
    h = health.wait_for(lambda h: _counter(h, "commands_applied") >= 1 and "rtf_percent" in h.counters, timeout=10)
    assert h.loop is not None and h.loop.rate_hz == 200.0 and h.state == "ok"
    assert h.rates_out.get("robot/state", 0.0) > 0.0
    seqs = [m.header.seq for m in state.messages[-50:]]
    assert seqs == sorted(seqs)
    assert proc.stop() == 0


def test_stale_command_stream_makes_the_robot_hold(bus, sim):
    proc, state, health, _ = sim("--command-timeout-s", "0.2")
    cmd = bus.publisher("robot/command", JointCommand)
    assert cmd.wait_matched(10)
    # a moving command stream (elbow ramps at 0.5 rad/s), then silence
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.5:
        t = time.monotonic() - t0
        cmd.put(JointCommand(header=cmd.header(), names=[ELBOW], position=[-0.6 - 0.5 * t], velocity=[-0.5]))
        time.sleep(0.01)
    h = health.wait_for(lambda h: _counter(h, "holding") == 1, timeout=10)
    assert h.state == "degraded" and "holding" in h.message
    assert _counter(h, "command_timeouts") >= 1
    time.sleep(0.3)
    a = state.messages[-1]
    time.sleep(0.5)
    b = state.messages[-1]
    assert abs(_q(a, ELBOW) - _q(b, ELBOW)) < 2e-3  # holds still
    assert _q(b, ELBOW) < -0.9  # where the stream left it, not back at the start
    # a fresh command ends the hold
    _send(cmd, lambda: JointCommand(header=cmd.header(), names=[ELBOW], position=[-0.6]), times=5)
    health.wait_for(lambda h: _counter(h, "holding") == 0 and h.state == "ok", timeout=10)
    proc.stop()


def test_push_displaces_the_arm_into_the_table_and_contact_appears(bus, sim):
    proc, state, health, contacts = sim("--scene", "true")
    report = contacts.wait_for(lambda r: len(r.objects) == 3, timeout=20)
    assert {o.name for o in report.objects} == {"cube", "can", "ball"}
    assert not any(c.body.startswith("gripper_left") for c in report.contacts)
    q_before = state.messages[-1]
    push = bus.publisher("sim/wrench", ExternalWrench)
    assert push.wait_matched(10)
    push.put(ExternalWrench(header=push.header(), body="gripper_left_base_link", force=[150.0, 0.0, 0.0],
                            duration_s=1.5))
    hit = contacts.wait_for(lambda r: "gripper_left_base_link" in r.applied and any(
        c.body.startswith("gripper_left") and c.other == "table" and c.force[0] < -5.0 for c in r.contacts),
        timeout=20)
    assert hit is not None  # the table pushes the hand back (-x)
    pushed = state.messages[-1]
    moved = max(abs(a - b) for a, b in zip(pushed.q, q_before.q))
    assert moved > 0.03
    # after the push ends the hand leaves the table and the applied list empties
    contacts.wait_for(lambda r: not r.applied and not any(c.body.startswith("gripper_left") for c in r.contacts),
                      timeout=20)
    rejected = ExternalWrench(header=push.header(), body="no_such_link", force=[1.0, 0.0, 0.0])
    push.put(rejected)
    health.wait_for(lambda h: _counter(h, "wrenches_rejected") >= 1 and _counter(h, "wrenches_applied") >= 1,
                    timeout=10)
    proc.stop()


def test_gripper_closes_and_opens(bus, sim):
    proc, state, health, _ = sim()
    hands = bus.publisher("robot/hands", HandCommand)
    _send(hands, lambda: HandCommand(header=hands.header(), side="left", action="close"))
    state.wait_for(lambda s: _q(s, "gripper_left_joint") < -0.9, timeout=20)
    assert abs(_q(state.messages[-1], "gripper_right_joint")) < 0.05  # the other hand did not move
    _send(hands, lambda: HandCommand(header=hands.header(), side="both", action="open"))
    state.wait_for(lambda s: _q(s, "gripper_left_joint") > -0.1, timeout=20)
    _send(hands, lambda: HandCommand(header=hands.header(), side="right", action="close", closure=0.5))
    state.wait_for(lambda s: abs(_q(s, "gripper_right_joint") + 0.5) < 0.1, timeout=20)
    proc.stop()


def test_malformed_commands_are_counted_and_ignored(bus, sim):
    proc, state, health, _ = sim("--command-timeout-s", "5")
    cmd = bus.publisher("robot/command", JointCommand)
    assert cmd.wait_matched(10)
    q0 = _q(state.messages[-1], ELBOW)
    for _ in range(3):
        bus.put_raw("robot/command", b"\x00garbage")
        bus.put_raw("robot/command", b'{"header": {"source": "x", "seq": 0, "stamp_ns": 1, "wall_ns": 1}, '
                                     b'"names": ["arm_left_4_joint"], "position": [NaN]}')
        cmd.put(JointCommand(header=cmd.header(), names=["no_such_joint"], position=[0.0]))
        time.sleep(0.05)
    h = health.wait_for(lambda h: _counter(h, "decode_errors:robot/command") >= 4
                        and _counter(h, "commands_rejected") >= 2, timeout=15)
    assert _counter(h, "commands_applied") == 0
    assert abs(_q(state.messages[-1], ELBOW) - q0) < 0.03  # nothing moved (beyond settling under gravity)
    # out of range: clamped to the joint limit (elbow upper limit is 0), counted
    _send(cmd, lambda: JointCommand(header=cmd.header(), names=[ELBOW], position=[2.0]))
    health.wait_for(lambda h: _counter(h, "commands_clamped_values") >= 1, timeout=10)
    s = state.wait_for(lambda s: _q(s, ELBOW) > -0.05, timeout=20)
    assert _q(s, ELBOW) <= 0.02
    # an older command from the same source (out of order) is dropped and counted
    newest = cmd.header()
    cmd.put(JointCommand(header=newest, names=[ELBOW], position=[-0.3]))
    stale = msgspec.structs.replace(newest, seq=newest.seq + 1, stamp_ns=newest.stamp_ns - 1_000_000_000)
    cmd.put(JointCommand(header=stale, names=[ELBOW], position=[-2.0]))
    health.wait_for(lambda h: _counter(h, "commands_out_of_order") >= 1, timeout=10)
    s = state.wait_for(lambda s: abs(_q(s, ELBOW) + 0.3) < 0.03, timeout=20)
    time.sleep(0.5)
    assert abs(_q(state.messages[-1], ELBOW) + 0.3) < 0.03  # the stale -2.0 was not applied
    # the service is still alive and publishing
    n = len(state.messages)
    state.wait_count(n + 20, timeout=10)
    assert proc.proc.poll() is None
    proc.stop()


def test_free_running_steps_and_reports_its_real_time_factor(bus, sim):
    # no speed assertion here (a loaded machine decides it): bench/sim.py measures the RTF
    proc, state, health, _ = sim("--speed", "0")
    a = health.wait_for(lambda h: _counter(h, "rtf_percent") > 0 and _counter(h, "physics_steps") > 0, timeout=20)
    b = health.wait_for(lambda h: _counter(h, "physics_steps") > _counter(a, "physics_steps"), timeout=20)
    assert "rtf=" in b.message and _counter(b, "sim_time_ms") > _counter(a, "sim_time_ms")
    proc.stop()


def test_unknown_profile_exits_with_a_clear_error(bus, start_service):
    p = start_service("sim", "--profile", "no_such_robot", wait=False)
    code = p.proc.wait(60)
    assert code == 2
    assert "unknown robot" in p.output()


def test_camera_writes_rgb_and_depth_behind_a_flag(bus, sim, tmp_path):
    proc, state, health, _ = sim("--scene", "true", "--camera-hz", "2", "--camera-dir", str(tmp_path),
                                 "--camera-views", "head,overview", "--camera-width", "64", "--camera-height", "48")
    h = health.wait_for(lambda h: _counter(h, "camera_frames") >= 2 or _counter(h, "camera_errors") >= 1, timeout=30)
    if _counter(h, "camera_errors"):
        pytest.skip(f"no headless OpenGL on this machine: {proc.output()[-300:]}")
    import cv2
    import numpy as np

    for view in ("head", "overview"):
        rgb = cv2.imread(str(tmp_path / f"{view}_rgb.png"))
        depth = np.load(tmp_path / f"{view}_depth.npy")
        assert rgb.shape == (48, 64, 3) and depth.shape == (48, 64) and rgb.std() > 1
        assert np.all(np.isfinite(depth)) and depth.min() > 0.05
    assert not list(tmp_path.glob(".*tmp*"))  # replaced atomically, no leftovers
    assert state.messages[-1].header.seq > 10  # the simulation kept running meanwhile
    proc.stop()


def test_camera_flag_without_a_folder_is_a_usage_error(bus, start_service):
    p = start_service("sim", "--camera-hz", "1", wait=False)
    assert p.proc.wait(60) == 2
    assert "--camera-dir" in p.output()


def test_floating_base_publishes_the_legs_and_the_torso_imu(bus, sim):
    from kagami.protocol import Imu

    imu = bus.collect("robot/imu", Imu)
    proc, state, health, _ = sim("--base", "floating")
    first = imu.wait_count(20, timeout=30)[0]
    assert first.frame == "torso_2_link" and first.sample_ns is not None
    assert "leg_left_4_joint" in state.messages[-1].names
    # standing: on average over 40 samples (the legs vibrate a little, see the README) the
    # accelerometer reads about 1 g and the gyro about nothing
    recent = imu.wait_count(60, timeout=30)[-40:]
    accel = [sum(m.linear_acceleration[i] for m in recent) / len(recent) for i in range(3)]
    gyro = [sum(m.angular_velocity[i] for m in recent) / len(recent) for i in range(3)]
    assert 9.3 < sum(a * a for a in accel) ** 0.5 < 10.3
    assert max(abs(w) for w in gyro) < 0.05
    seqs = [m.header.seq for m in imu.messages[-20:]]
    assert seqs == sorted(seqs)
    assert proc.stop() == 0


def test_fixed_base_publishes_no_imu(bus, sim):
    from kagami.protocol import Imu

    imu = bus.collect("robot/imu", Imu)
    proc, state, _, _ = sim()
    state.wait_count(100, timeout=30)
    assert imu.messages == [] and "leg_left_4_joint" not in state.messages[-1].names
    assert proc.stop() == 0
