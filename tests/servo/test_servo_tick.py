"""ServoCore ticks on the real Talos model without a network: outputs, modes and timing horizon."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.robot import default_params_path
from kagami.servo import modes
from kagami.servo.core import CoreConfig, ServoCore
from kagami.servo.timing import TickGrid
from kagami.servo.transformer import UnitParams, unit_torque

P = 5_000_000


@pytest.fixture
def core(talos) -> ServoCore:
    unit = UnitParams.load(default_params_path("talos"))
    return ServoCore(talos.dynamics, unit, talos.limits(unit), CoreConfig(adaptive_lead=False, lead_s=0.0))


def _state(core, k, q, qd=None):  # noqa: ANN001
    n = len(q)
    core.on_state(list(core.names), q.tolist(), (np.zeros(n) if qd is None else qd).tolist(), [0.0] * n,
                  stamp_ns=k * P + 1, recv_ns=k * P + 2)


def _ref(core, k, q):  # noqa: ANN001
    z = [0.0] * len(q)
    core.on_reference(list(core.names), q.tolist(), z, z, source="r", seq=k, stamp_ns=k * P, recv_ns=k * P)


def test_tick_tracks_halts_on_stale_reference_and_estop_holds(core, talos):
    q0 = talos.q_reference
    assert core.tick(0) is None  # no state yet: no command
    for k in range(1, 6):
        _state(core, k, q0)
        _ref(core, k, q0)
        res = core.tick(k * P + 3)
    assert core.mode.mode == "tracking"
    # at rest on the reference the unit is asked for exactly the gravity torque
    g = talos.dynamics.gravity(q0)
    np.testing.assert_allclose(res.tau, g + 0.0, atol=1e-6)
    np.testing.assert_allclose(unit_torque(core.unit, res.position, res.velocity, q0, np.zeros_like(q0)), g, atol=1e-6)
    # references stop: halted after the 100 ms timeout, holding the posture
    k = 6
    while core.mode.mode == "tracking":
        _state(core, k, q0)
        last = core.tick(k * P + 3)
        k += 1
    assert core.mode.reason == "reference stale" and (k - 5) * P / 1e9 == pytest.approx(0.1, abs=0.011)
    core.on_command("estop")
    _state(core, k, q0 + 0.01)
    res = core.tick(k * P + 3)
    assert core.mode.mode == "estop" and res.tau is None
    # the position last commanded when the e-stop arrived (no step: the unit already holds it,
    # gravity offset included), latched then, not at the tick; the unit holds it
    np.testing.assert_allclose(res.position, last.position)
    np.testing.assert_allclose(res.velocity, 0.0)
    c = core.counters()
    assert c["position_holds"] >= 1 and c["mode_changes"] == 3


def test_wrong_references_and_states_are_rejected(core, talos):
    q0 = talos.q_reference
    with pytest.raises(ValueError, match="missing joints"):
        core.on_state(["torso_1_joint"], [0.0], [0.0], [0.0], stamp_ns=1, recv_ns=1)
    _state(core, 2, q0)
    with pytest.raises(ValueError, match="out of order"):
        _state(core, 1, q0)
    with pytest.raises(ValueError, match="unknown joints"):
        names = [*core.names, "extra_joint"]
        z = [0.0] * len(names)
        core.on_reference(names, z, z, z, source="r", seq=0, stamp_ns=0, recv_ns=0)
    _ref(core, 3, q0)
    with pytest.raises(ValueError, match="out of order"):
        _ref(core, 3, q0)
    assert core.counters()["ref_rejected"] == 2 and core.counters()["state_rejected"] == 2


def test_tick_grid_horizon():
    grid = TickGrid(0.005, fallback_s=0.004, unit_delay_s=0.001)
    assert grid.horizon_s(0, 0) == 0.004  # nothing learnt yet: fallback
    phase = 3_100_000
    rng = np.random.default_rng(0)
    for k in range(50):
        s = phase + k * P + int(rng.integers(200_000, 1_500_000))
        grid.observe(s, s + 100_000)
    state = phase + 49 * P + 900_000
    assert grid.horizon_s(state, phase + 49 * P + 2_000_000) == pytest.approx(0.0035)  # before the next tick
    assert grid.horizon_s(state, phase + 50 * P + 1_000_000) == pytest.approx(0.0085)  # just missed it
    grid.observe(10**12, 10**9)  # a remote clock: stamps not comparable
    assert grid.horizon_s(state, state) == 0.004


def _tracking(core, q0, ticks=5):  # noqa: ANN001
    for k in range(1, ticks + 1):
        _state(core, k, q0)
        _ref(core, k, q0)
        res = core.tick(k * P + 3)
    assert core.mode.mode == "tracking"
    return res


def test_estop_latches_on_arrival_and_overrides_a_tick_already_running(core, talos):
    """The safety path (issue 18): the e-stop is latched by the thread that delivers it, with the
    last commanded position as its hold; a tick that drained its inputs before it came produces
    a command the service replaces by that hold; the next tick applies it."""
    q0 = talos.q_reference
    last = _tracking(core, q0)
    assert not core.estop_pending() and core.latch == "none"
    hold = core.latch_estop()
    np.testing.assert_allclose(hold, last.position)
    assert core.estop_pending()
    over = core.estop_hold(last)
    np.testing.assert_allclose(over.position, last.position)
    np.testing.assert_allclose(over.velocity, 0.0)
    _state(core, 6, q0 + 0.02)
    res = core.tick(6 * P + 3)
    assert core.mode.mode == "estop" and core.latch == "estop" and not core.estop_pending()
    np.testing.assert_allclose(res.position, last.position)
    assert core.counters()["estop_overrides"] == 1


def test_a_servo_started_latched_ignores_fresh_references(core, talos):
    unit = UnitParams.load(default_params_path("talos"))
    latched = ServoCore(talos.dynamics, unit, talos.limits(unit), CoreConfig(adaptive_lead=False, lead_s=0.0),
                        start=modes.ModeState("estop", "e-stop latched before restart"), latch="estop")
    q0 = talos.q_reference
    for k in range(1, 30):
        _state(latched, k, q0)
        _ref(latched, k, q0)
        res = latched.tick(k * P + 3)
        assert latched.mode.mode == "estop" and res.tau is None
        np.testing.assert_allclose(res.position, q0)  # no last command: the measured posture
    latched.on_command("reset")
    _state(latched, 30, q0)
    _ref(latched, 30, q0)
    latched.tick(30 * P + 3)
    assert latched.mode.mode == "halted" and latched.latch == "stop"


def test_hold_is_relatched_where_the_robot_is_after_a_state_outage(core, talos):
    """A restarted robot (a sim back at its start pose) is held where it is, not driven back."""
    q0 = talos.q_reference
    _tracking(core, q0)
    core.on_command("estop")
    _state(core, 6, q0)
    core.tick(6 * P + 3)
    assert core.mode.mode == "estop"
    t = 6 * P + 3 + int(3e9)  # no state for 3 s: stale (timeout + wall margin)
    core.tick(t)
    _state(core, 2000, q0 + 0.05)  # the robot is back, elsewhere
    res = core.tick(t + P)
    assert core.mode.mode == "estop"
    np.testing.assert_allclose(res.position, q0 + 0.05)
    assert core.counters()["hold_relatched"] == 1


def test_a_restarted_robot_is_not_driven_to_the_late_hold_from_before_the_outage(core, talos):
    """The robot dies while the servo tracks: its states first come late (the servo holds the last
    command, a *late hold*), then stale (halted). A restarted robot is elsewhere and its first state
    reaches the tick late too (a sim starting up): the command is where the robot is now, never the
    late hold from before the outage (seen in tests/faults: a restarted sim driven 0.8 rad back)."""
    q0 = talos.q_reference
    _tracking(core, q0)
    k_ref = 6
    t = 5 * P + 3
    for _ in range(20):  # the robot has died: references go on, states do not (late, then stale)
        t += P
        _ref(core, k_ref, q0)
        k_ref += 1
        core.tick(t)
    t += int(3e9)
    _ref(core, k_ref, q0)
    core.tick(t)
    assert core.mode.mode == "halted" and core.mode.reason == "robot state stale"
    back = q0 + 0.3  # the restarted robot, at its start pose
    n = len(back)
    core.on_state(list(core.names), back.tolist(), [0.0] * n, [0.0] * n, stamp_ns=t + 1, recv_ns=t + 2)
    res = core.tick(t + 2 + int(0.2e9))  # its first state, 200 ms old when the tick takes it
    assert core.mode.mode == "halted"
    np.testing.assert_allclose(res.position, back)
    assert core.counters()["hold_relatched"] == 1


def test_references_are_stale_at_once_when_their_source_leaves(core, talos):
    q0 = talos.q_reference
    _tracking(core, q0)
    assert not core.on_source_gone("someone-else")
    assert core.on_source_gone("r")
    _state(core, 6, q0)
    core.tick(6 * P + 3)
    assert core.mode.mode == "halted" and core.mode.reason == "reference stale"


def test_one_far_future_stamp_does_not_lock_out_the_real_streams(core, talos):
    """A state or reference stamped far ahead (a fuzzer, a clock jump) is accepted, the real stream
    is then refused as out of order — but only until the servo has halted on it (the timeouts):
    then it re-synchronises and the servo can resume."""
    q0 = talos.q_reference
    _tracking(core, q0)
    n = len(q0)
    far = 10**18
    core.on_state(list(core.names), q0.tolist(), [0.0] * n, [0.0] * n, stamp_ns=far, recv_ns=6 * P)
    z = [0.0] * n
    core.on_reference(list(core.names), q0.tolist(), z, z, source="r", seq=10**12, stamp_ns=far, recv_ns=6 * P)
    with pytest.raises(ValueError, match="out of order"):
        _state(core, 7, q0)
    with pytest.raises(ValueError, match="out of order"):
        _ref(core, 7, q0)
    k = 6 + int(0.6e9 / P)  # past both timeouts
    _state(core, k, q0)
    _ref(core, k, q0)
    c = core.counters()
    assert c["state_resynced"] == 1 and c["ref_out_of_order"] == 1


def test_a_teleporting_reference_is_followed_at_the_velocity_limit(core, talos):
    """A reference jumping 0.5 rad in one frame moves the tracked reference by at most
    q̇_max · dt per tick, so the command stays continuous (issue 18: 0.33 rad steps before)."""
    from kagami.servo.safety import slew_limit

    q, n = slew_limit(np.array([1.0, -1.0, 0.1]), np.zeros(3), np.array([0.2, 0.2, 0.2]))
    np.testing.assert_allclose(q, [0.2, -0.2, 0.1])
    assert n == 2 and slew_limit(q, None, np.zeros(3))[1] == 0
    q0 = talos.q_reference
    cfg = CoreConfig(adaptive_lead=False, lead_s=0.0, blend_s=0.001)
    unit = UnitParams.load(default_params_path("talos"))
    c = ServoCore(talos.dynamics, unit, talos.limits(unit), cfg)
    for k in range(1, 8):
        _state(c, k, q0)
        _ref(c, k, q0)
        c.tick(k * P + 3)
    assert c.mode.mode == "tracking"
    j = list(c.names).index("arm_left_4_joint")
    jumped = q0.copy()
    jumped[j] -= 0.5
    _state(c, 8, q0)
    _ref(c, 8, jumped)
    c.tick(8 * P + 3)
    assert c.counters()["ref_slew_limited"] == 1
    assert c._slew_prev is not None  # noqa: SLF001
    tracked = c._slew_prev[0]  # noqa: SLF001
    assert abs(tracked[j] - q0[j]) == pytest.approx(c.limits.qd_max[j] * P / 1e9)
