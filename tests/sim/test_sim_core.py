"""Pure core of the sim: command validation and watchdog, wrench schedule, pacing, contacts, and the
per-tick core (SimCore) that combines them, driven directly with messages and a test clock."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from kagami.protocol import ContactReport, ExternalWrench, HandCommand, Header, JointCommand, JointState
from kagami.robot import load_profile
from kagami.sim.command import CommandError, CommandState, closure_of, hand_targets, validate_command
from kagami.sim.contacts import object_poses, robot_contacts
from kagami.sim.core import SimCore, SimSettings
from kagami.sim.model import build_model
from kagami.sim.pacing import Pacer, RealTimeFactor
from kagami.sim.physics import Simulator
from kagami.sim.wrench import WrenchSchedule


@pytest.fixture(scope="module")
def sim():
    return build_model(load_profile("talos"))


@pytest.fixture(scope="module")
def scene():
    return build_model(load_profile("talos"), scene=True)


# ---------------------------------------------------------------- commands

def test_command_validation_clamps_and_rejects(sim):
    i = sim.index("arm_left_4_joint")
    t = validate_command(sim, ["arm_left_4_joint"], [5.0], [100.0])
    assert t.index.tolist() == [i]
    assert t.position[0] == sim.upper[i] and t.velocity[0] == sim.velocity_limit[i]
    assert t.clamped == 2
    ok = validate_command(sim, ["arm_left_4_joint"], [-0.3])
    assert ok.clamped == 0 and ok.velocity[0] == 0.0
    for bad in ((["nope"], [0.0], None), (["arm_left_4_joint"], [float("nan")], None),
                (["arm_left_4_joint"], [0.0], [float("inf")]), (["arm_left_4_joint", "arm_left_4_joint"], [0, 0], None),
                (["arm_left_4_joint"], [0.0, 1.0], None)):
        with pytest.raises(CommandError):
            validate_command(sim, *bad)


def test_watchdog_holds_the_measured_position_after_the_timeout(sim):
    state = CommandState(sim, timeout_s=0.2)
    np.testing.assert_array_equal(state.position, sim.reference)
    i = sim.index("arm_left_4_joint")
    g = sim.hands["left"].index[0]
    state.apply(hand_targets(sim, "left", 1.0), joint_command=False)
    state.apply(validate_command(sim, ["arm_left_4_joint"], [-1.0], [-0.5]), 10.0)
    q = sim.reference.copy()
    q[i] = -0.8
    q[g] = -0.4  # gripper blocked by an object
    assert not state.check(10.1, q)
    assert state.position[i] == -1.0 and state.velocity[i] == -0.5
    assert state.check(10.25, q)
    assert state.position[i] == -0.8 and state.velocity[i] == 0.0  # held where it is, at rest
    assert state.position[g] == sim.hands["left"].closed[0]  # hands keep squeezing
    assert state.timeouts == 1
    q[i] = -0.7
    assert state.check(11.0, q) and state.position[i] == -0.8  # latched: does not follow
    state.apply(validate_command(sim, ["arm_left_4_joint"], [-0.2]), 11.1)
    assert not state.check(11.2, q) and state.position[i] == -0.2
    assert state.timeouts == 1
    with pytest.raises(ValueError):
        CommandState(sim, 0.0)


def test_never_commanded_joints_are_not_affected_by_the_watchdog(sim):
    state = CommandState(sim, timeout_s=0.1)
    assert not state.check(100.0, np.zeros(len(sim.joints)))  # no command yet: nothing to time out
    np.testing.assert_array_equal(state.position, sim.reference)


def test_hand_targets(sim):
    both = hand_targets(sim, "both", 1.0)
    assert len(both.index) == 2 and np.allclose(both.position, -1.0)
    half = hand_targets(sim, "right", closure_of("open", 0.5))
    assert half.position[0] == pytest.approx(-0.5)
    assert closure_of("close", None) == 1.0 and closure_of("open", None) == 0.0
    with pytest.raises(CommandError):
        hand_targets(sim, "middle", 1.0)


# ---------------------------------------------------------------- pushes

def test_wrench_schedule_switches_on_and_off_and_caps():
    w = WrenchSchedule(nbody=5, max_force=100.0)
    w.add("a", 2, np.array([10.0, 0, 0]), np.zeros(3), start=1.0, duration=0.5)
    w.add("a", 2, np.array([0, 5.0, 0]), np.array([0, 0, 1.0]), start=1.2, duration=0.5)
    w.add("b", 3, np.array([0, 0, 1000.0]), np.zeros(3), start=1.0, duration=0.1)
    assert w.capped == 1
    assert w.next_change(0.0) == 1.0 and w.next_change(1.0) == pytest.approx(1.1)
    assert np.allclose(w.xfrc(1.05)[3, :3], [0, 0, 100.0])
    assert np.allclose(w.xfrc(1.3)[2], [10, 5, 0, 0, 0, 1])
    assert np.allclose(w.xfrc(1.6)[2], [0, 5, 0, 0, 0, 1])
    assert not w.xfrc(2.0).any() and not w.active(2.0)
    assert w.next_change(2.0) == float("inf")
    with pytest.raises(ValueError):
        w.add("c", 7, np.zeros(3), np.zeros(3), 0.0, 1.0)


def test_push_lasts_its_duration_in_simulated_time(sim):
    s = Simulator(sim)
    s.set_targets(sim.reference, np.zeros(len(sim.joints)))
    body = sim.body_id("arm_left_7_link")
    s.push("arm_left_7_link", np.array([30.0, 0, 0]), np.zeros(3), duration=0.0105)
    s.advance(5)
    assert s.data.xfrc_applied[body, 0] == 30.0 and s.applied() == ["arm_left_7_link"]
    s.advance(5)
    assert s.data.xfrc_applied[body, 0] == 30.0
    s.advance(1)
    assert s.data.xfrc_applied[body, 0] == 0.0 and s.applied() == []
    with pytest.raises(KeyError):
        s.push("no_such_link", np.zeros(3), np.zeros(3), 1.0)


# ---------------------------------------------------------------- pacing

def test_pacer_follows_wall_time_times_speed():
    p = Pacer(dt=0.001, speed=2.0, max_lag_s=0.1)
    assert p.steps_due(100.0, 0.0) == 0
    assert p.steps_due(100.005, 0.0) == 10
    assert p.steps_due(100.010, 0.010) == 10
    # far behind (overload): at most max_lag of simulated time, counted
    assert p.steps_due(105.0, 0.020) == 100 and p.lag_drops == 1
    assert p.steps_due(105.005, 0.120) == 10
    with pytest.raises(ValueError):
        Pacer(dt=0.001, speed=0.0).steps_due(0.0, 0.0)
    with pytest.raises(ValueError):
        Pacer(dt=0.001, speed=-1.0)


def test_pacer_catches_up_over_several_ticks_when_capped():
    """Behind (a descheduled process), at most max_steps per tick: the state goes out every tick."""
    p = Pacer(dt=0.001, speed=1.0, max_steps=20)
    sim = 0.0
    assert p.steps_due(100.0, sim) == 0
    due = []
    for wall in (100.1, 100.105, 100.110, 100.115, 100.120, 100.125, 100.130):  # 100 ms behind, then ticking
        n = p.steps_due(wall, sim)
        due.append(n)
        sim += n * 0.001
    assert due == [20, 20, 20, 20, 20, 20, 10] and sim == pytest.approx(0.130) and p.lag_drops == 0
    assert p.steps_due(101.0, sim) == 20 and p.lag_drops == 1  # far behind: the lag is still dropped
    with pytest.raises(ValueError):
        Pacer(dt=0.001, speed=1.0, max_steps=0)


def test_real_time_factor():
    r = RealTimeFactor(window_s=1.0)
    assert r.value() == 0.0
    for k in range(30):
        r.add(k * 0.1, k * 0.3)
    assert r.value() == pytest.approx(3.0)


# ---------------------------------------------------------------- contacts

def test_contact_force_on_the_robot_points_away_from_the_obstacle(scene):
    s = Simulator(scene)
    s.set_targets(scene.reference, np.zeros(len(scene.joints)))
    s.advance(500)
    assert robot_contacts(scene, s.data) == []  # the reference posture touches nothing
    s.push("gripper_left_base_link", np.array([150.0, 0, 0]), np.zeros(3), duration=1.0)
    s.advance(800)
    contacts = [c for c in robot_contacts(scene, s.data) if c.other == "table"]
    assert contacts and all(c.body in {scene.model.body(b).name for b in scene.robot_bodies} for c in contacts)
    total = np.sum([c.force for c in contacts], axis=0)
    assert total[0] < -5.0  # the table edge pushes the hand back
    assert all(0.2 < c.position[0] < 0.3 for c in contacts)  # at the table's front edge (x = 0.25)


def test_object_poses_are_unit_quaternions_on_the_table(scene):
    s = Simulator(scene)
    s.advance(200)
    poses = object_poses(scene, s.data)
    assert [p.name for p in poses] == ["cube", "can", "ball"]
    for p in poses:
        assert np.linalg.norm(p.quaternion) == pytest.approx(1.0)
        assert 0.25 < p.position[0] < 0.65


def test_self_collision_stops_the_hand_at_the_torso(sim):
    s = Simulator(sim)
    q = sim.reference.copy()
    for name, value in (("arm_left_1_joint", -0.24), ("arm_left_2_joint", 0.78), ("arm_left_3_joint", -2.24),
                        ("arm_left_4_joint", -2.32)):
        q[sim.index(name)] = value
    s.set_targets(q, np.zeros(len(sim.joints)))
    s.advance(2000)
    robot = {sim.model.body(b).name for b in sim.robot_bodies}
    selfc = [c for c in robot_contacts(sim, s.data) if c.other in robot]
    assert any("torso" in c.other or "torso" in c.body for c in selfc)
    assert np.max(np.abs(s.state()[0] - q)) > 0.05  # blocked: the commanded posture is not reached
    free = build_model(load_profile("talos"), self_collision=False)
    f = Simulator(free)
    f.set_targets(q, np.zeros(len(free.joints)))
    f.advance(2000)
    assert robot_contacts(free, f.data) == []


def test_pacer_wall_at_is_the_states_measurement_time():
    """A tick that starts late (or is preempted before publishing) still reports when its simulated
    time was due on the wall clock: the interval between two states is the simulated one."""
    p = Pacer(0.001, 1.0)
    assert p.wall_at(0.0) is None  # before the first tick
    sim = 0.0
    p.steps_due(100.0, sim)
    for wall in (100.005, 100.013, 100.0151, 100.020):  # late, then catching up
        sim += p.steps_due(wall, sim) * 0.001
        assert p.wall_at(sim) == pytest.approx(wall, abs=0.0005 + 1e-9)
    assert p.wall_at(0.010) == pytest.approx(100.010)
    assert Pacer(0.001, 2.0).wall_at(1.0) is None  # no schedule yet
    fast = Pacer(0.001, 2.0)
    fast.steps_due(10.0, 0.0)
    assert fast.wall_at(1.0) == pytest.approx(10.5)  # twice real time
    assert Pacer(0.001, 0.0).wall_at(1.0) is None  # free-running: no schedule


# ---------------------------------------------------------------- the per-tick core

ELBOW = "arm_left_4_joint"
T0 = 100_000_000_000
"""ns on the loop's monotonic clock: the first tick."""
TICK = 5_000_000
"""ns between two ticks at 200 Hz."""


class Clock:
    """A monotonic clock (seconds) that moves ``step`` on every reading."""

    def __init__(self, t: float = 100.0, step: float = 0.0) -> None:
        self.t, self.step = t, step

    def __call__(self) -> float:
        t = self.t
        self.t += self.step
        return t


def _header(stamp_ns: int, source: str = "servo", seq: int = 0) -> Header:
    return Header(source=source, seq=seq, stamp_ns=stamp_ns, wall_ns=stamp_ns)


def _command(position: float, stamp_ns: int, source: str = "servo", name: str = ELBOW) -> JointCommand:
    return JointCommand(header=_header(stamp_ns, source), names=[name], position=[position])


def _ticks(core: SimCore, n: int, start: int = T0) -> list:
    return [core.tick(start + k * TICK) for k in range(n)]


def test_core_applies_joint_commands_and_publishes_the_state_they_cause(sim):
    core = SimCore(sim, SimSettings(command_timeout_s=5.0))
    i = sim.index(ELBOW)
    cmd = _command(-1.0, stamp_ns=T0 - 1)
    assert core.handle(cmd, T0) is None
    assert core.commands.position[i] == -1.0 and core.events == {"commands_applied": 1}
    out = _ticks(core, 300)[-1]  # 1.5 s
    assert out.state.q[i] == pytest.approx(-1.0, abs=0.03)
    assert out.state.origin == cmd.header.trace()  # the state is traced back to its command
    msg = out.state.message(_header(T0, "sim"))
    assert isinstance(msg, JointState) and msg.names == list(sim.joints) and len(msg.q) == len(msg.tau) == len(sim.joints)
    assert out.status.state == "ok" and out.status.message.startswith("rtf=")
    assert core.handle(_command(5.0, stamp_ns=T0), T0) is None  # beyond the limit: clamped, counted
    assert core.commands.position[i] == sim.upper[i] and core.events["commands_clamped_values"] == 1
    assert core.events["commands_applied"] == 2


def test_core_drops_out_of_order_commands_and_rejects_invalid_ones(sim):
    core = SimCore(sim)
    i = sim.index(ELBOW)
    assert core.handle(_command(-0.5, stamp_ns=2_000), T0) is None
    for stale in (_command(-2.0, stamp_ns=1_000), _command(-2.0, stamp_ns=2_000)):  # older, or not newer
        assert core.handle(stale, T0) is None
    assert core.events["commands_out_of_order"] == 2 and core.commands.position[i] == -0.5
    assert core.handle(_command(-0.7, stamp_ns=1_000, source="console"), T0) is None  # per source
    assert core.commands.position[i] == -0.7
    nan = _command(-0.3, stamp_ns=9_000)
    msgspec.structs.force_setattr(nan, "position", [float("nan")])  # (the bus's decoder refuses NaN too)
    for bad in (nan, _command(0.0, stamp_ns=9_000, name="no_such_joint")):
        r = core.handle(bad, T0)
        assert r is not None and (r.counter, r.topic) == ("commands_rejected", "robot/command")
        assert isinstance(r.error, CommandError)
    assert core.events["commands_rejected"] == 2 and core.commands.position[i] == -0.7
    assert core.handle(_command(-0.2, stamp_ns=3_000), T0) is None  # a rejected stamp does not count as seen
    assert core.commands.position[i] == -0.2
    assert core.events["commands_applied"] == 3
    assert core.counters()["commands_rejected"] == 2


def test_core_holds_when_the_command_stream_goes_stale(sim):
    core = SimCore(sim, SimSettings(command_timeout_s=0.2))
    core.handle(_command(-1.0, stamp_ns=T0), T0)
    outs = _ticks(core, 60)  # 0.3 s
    assert [o.status.state for o in outs[:40]] == ["ok"] * 40
    held = outs[-1]
    assert held.status.state == "degraded" and held.status.message.startswith("holding: last joint command 0.")
    c = core.counters()
    assert c["holding"] == 1 and c["command_timeouts"] == 1
    i = sim.index(ELBOW)
    assert core.commands.position[i] == pytest.approx(outs[40].state.q[i], abs=0.05)  # held where it was
    now = T0 + 60 * TICK
    core.handle(_command(-0.5, stamp_ns=now), now)
    assert core.tick(now).status.state == "ok" and core.counters()["holding"] == 0


def test_core_applies_hand_commands_and_pushes_and_rejects_bad_ones(scene):
    core = SimCore(scene)
    assert core.handle(HandCommand(header=_header(T0), side="left", action="close"), T0) is None
    g = scene.hands["left"].index[0]
    assert core.commands.position[g] == scene.hands["left"].closed[0]
    r = core.handle(HandCommand(header=_header(T0), side="middle", action="close"), T0)
    assert (r.counter, r.topic) == ("hand_commands_rejected", "robot/hands")
    push = ExternalWrench(header=_header(T0), body="gripper_left_base_link", force=[20.0, 0.0, 0.0], duration_s=1.0)
    assert core.handle(push, T0) is None
    r = core.handle(ExternalWrench(header=_header(T0), body="no_such_link", force=[1.0, 0.0, 0.0]), T0)
    assert (r.counter, r.topic) == ("wrenches_rejected", "sim/wrench")
    assert core.events == {"hand_commands_applied": 1, "hand_commands_rejected": 1, "wrenches_applied": 1,
                           "wrenches_rejected": 1}
    out = _ticks(core, 2)[0]
    assert out.contacts is not None and out.contacts.applied == ["gripper_left_base_link"]
    with pytest.raises(TypeError):
        core.handle(JointState(header=_header(T0), names=[], q=[], qd=[], tau=[]), T0)


def test_core_paces_the_physics_to_wall_time_times_speed(sim):
    core = SimCore(sim, SimSettings(speed=2.0))
    steps = [o.steps for o in _ticks(core, 4)]
    assert steps == [0, 10, 10, 10]  # 1 kHz physics at twice real time: 10 steps per 5 ms tick
    out = core.tick(T0 + 4 * TICK + 2 * TICK // 5)  # a tick 2 ms late still reports when its state was due
    assert out.steps == 14 and out.state.sample_ns == pytest.approx(T0 + 4 * TICK + 2 * TICK // 5, abs=250_000)
    assert core.sim.time == pytest.approx(0.044)
    late = core.tick(T0 + 10**9)  # 1 s stall: the lag beyond max_lag (0.25 s) dropped, counted ...
    assert late.steps == 40 and core.counters()["lag_drops"] == 1  # ... the rest caught up 4 ticks' worth a tick
    assert [o.steps for o in _ticks(core, 3, start=T0 + 10**9 + TICK)] == [40, 40, 40]


def test_core_free_runs_for_its_share_of_each_tick(sim):
    clock = Clock(step=0.0015)  # 1.5 ms per look at the clock
    core = SimCore(sim, SimSettings(speed=0.0), clock=clock)
    out = core.tick(T0)
    # budget 0.8 / 200 Hz = 4 ms: two looks before the deadline, one chunk of 10 steps each
    assert out.steps == 20 and out.state.sample_ns is None  # no schedule: no sample time
    assert core.counters()["physics_steps"] == 20
    assert core.tick(T0 + TICK).steps == 20 and core.rtf.value() > 0


def test_core_reports_contacts_at_their_rate_and_snapshots_on_request(scene):
    core = SimCore(scene, SimSettings(state_hz=200.0, contacts_hz=20.0))
    outs = _ticks(core, 21)
    assert [k for k, o in enumerate(outs) if o.contacts is not None] == [0, 10, 20]
    assert all(o.snapshot is None for o in outs)
    report = outs[20].contacts.message(_header(T0, "sim"))
    assert isinstance(report, ContactReport) and [o.name for o in report.objects] == ["cube", "can", "ball"]
    assert report.applied == [] and not any(c.body.startswith("gripper") for c in report.contacts)
    snap = SimCore(scene, SimSettings(snapshots=True)).tick(T0).snapshot
    assert snap is not None and snap.qpos.shape == (scene.model.nq,) and snap.time == 0.0
    with pytest.raises(ValueError, match="rates must be positive"):
        SimSettings(contacts_hz=0.0)
