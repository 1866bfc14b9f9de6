"""Staleness on the servo's own running time (issue 14): a stall of the servo itself (a busy
machine deschedules its process) does not halt a healthy robot; a dead robot or reference source
still halts the servo within its timeout when the servo ticks, and within the timeout plus
STALE_WALL_MARGIN_S when the servo is starved."""

from __future__ import annotations

import pytest

from kagami.servo.core import CoreConfig, ServoCore
from kagami.robot import default_params_path
from kagami.servo.staleness import OWN_STALL_CREDIT_S, STALE_WALL_MARGIN_S, InputAge
from kagami.servo.transformer import UnitParams

P = 5_000_000
MS = 1_000_000


def test_input_age_is_the_wall_age_at_the_servo_rate_and_credits_a_stall():
    age = InputAge()
    assert age.update(None, 0) is None and not age.fresh(None, 1, 0.5)
    assert InputAge().update(0, 700 * MS) == 700 * MS  # the first tick: the wall age
    assert age.update(2, 3) == 1  # a new message: its age since arrival
    for k in range(1, 200):  # regular ticks, no newer message: exactly the wall age
        assert age.update(2, 3 + k * P) == 1 + k * P
    # the servo stalls 880 ms; the message it sees was the newest before the stall
    t = 3 + 199 * P + 880 * MS
    assert age.update(2, t) == 1 + 199 * P + OWN_STALL_CREDIT_S * 1e9
    # another stall of 1 s; a message that arrived 10 ms into it, seen only now: one credit old
    assert age.update(t + 10 * MS, t + 1000 * MS) == OWN_STALL_CREDIT_S * 1e9
    with pytest.raises(ValueError):
        InputAge(credit_s=0.0)


def test_fresh_is_bounded_on_the_wall_clock():
    age = InputAge()
    t, timeout = 0, 0.5
    assert age.fresh(0, t, timeout)
    while age.fresh(0, t, timeout):  # a starved servo: one tick every 200 ms, a dead source
        t += 200 * MS
    assert timeout + STALE_WALL_MARGIN_S < t / 1e9 <= timeout + STALE_WALL_MARGIN_S + 0.2  # the first tick past it


@pytest.fixture
def core(talos) -> ServoCore:
    unit = UnitParams.load(default_params_path("talos"))
    return ServoCore(talos.dynamics, unit, talos.limits(unit),
                     CoreConfig(adaptive_lead=False, lead_s=0.0, blend_s=0.001))


def _inputs(core: ServoCore, talos, t_ns: int, k: int) -> None:  # noqa: ANN001
    names, q0, z = list(talos.names), talos.q_reference, [0.0] * len(talos.names)
    core.on_state(names, q0.tolist(), z, z, stamp_ns=t_ns - 2, recv_ns=t_ns - 1)
    core.on_reference(names, q0.tolist(), z, z, source="r", seq=k, stamp_ns=t_ns - 2, recv_ns=t_ns - 1)


def test_a_stall_of_the_servo_itself_does_not_halt_a_healthy_robot(core, talos):
    t = 0
    for k in range(1, 20):
        t = k * P
        _inputs(core, talos, t, k)
        core.tick(t + 3)
    assert core.mode.mode == "tracking"
    # the servo's process is descheduled 0.88 s (> state timeout 0.5 s, > reference timeout 0.1 s):
    # it wakes up before its input callbacks have delivered what arrived meanwhile
    t += 880 * MS
    held = core.tick(t)
    assert core.mode.mode == "tracking", core.mode  # no halt ...
    assert held.tau is None  # ... but no torque from the old state either: the robot holds its posture
    for k in range(20, 25):  # the queued inputs arrive: tracking goes on
        t += P
        _inputs(core, talos, t, k)
        res = core.tick(t + 3)
    assert core.mode.mode == "tracking" and res.tau is not None


def test_a_dead_robot_halts_a_starved_servo_within_the_wall_bound(core, talos):
    t = 0
    for k in range(1, 20):
        t = k * P
        _inputs(core, talos, t, k)
        core.tick(t + 3)
    last = t
    while core.mode.mode == "tracking":  # the servo ticks only every 150 ms; the robot is dead
        t += 150 * MS
        names, q0, z = list(talos.names), talos.q_reference, [0.0] * len(talos.names)
        core.on_reference(names, q0.tolist(), z, z, source="r", seq=t, stamp_ns=t - 2, recv_ns=t - 1)
        core.tick(t)
    assert core.mode.reason == "robot state stale"
    assert (t - last) / 1e9 <= core.cfg.state_timeout_s + STALE_WALL_MARGIN_S + 0.15
