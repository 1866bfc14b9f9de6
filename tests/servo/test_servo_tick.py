"""ServoCore ticks on the real Talos model without a network: outputs, modes and timing horizon."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.robot import default_params_path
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
