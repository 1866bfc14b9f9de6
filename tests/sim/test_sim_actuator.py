"""The position control unit (paper Fig. 4) behaves as the profile says: the MuJoCo actuator is the
cascade, static stiffness is kp, the step response is the second-order law, velocity feed-forward
removes the ramp lag, and the torque limit saturates the output."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from kagami.robot import load_profile
from kagami.sim.actuator import PositionControlUnit, closed_loop, from_params, mujoco_ctrl, torque
from kagami.sim.model import build_model
from kagami.sim.physics import Simulator

PAN = "head_2_joint"  # turns about the vertical axis: no gravity load, the cleanest single joint


@pytest.fixture(scope="module")
def profile():
    return load_profile("talos")


@pytest.fixture(scope="module")
def sim(profile):
    return build_model(profile, passive=False)


def _settled(sim, q_c=None) -> Simulator:
    s = Simulator(sim)
    s.set_targets(sim.reference if q_c is None else q_c, np.zeros(len(sim.joints)))
    s.advance(3000)
    return s


def test_mujoco_actuator_force_is_the_cascade(sim):
    rng = np.random.default_rng(3)
    s = Simulator(sim)
    n = len(sim.joints)
    for _ in range(5):
        q_c = rng.uniform(sim.lower, sim.upper)
        qd_c = rng.uniform(-1, 1, n)
        s.data.qpos[sim.qpos_adr] = rng.uniform(sim.lower, sim.upper)
        s.data.qvel[sim.dof_adr] = rng.uniform(-2, 2, n)
        s.set_targets(q_c, qd_c)
        mujoco.mj_forward(sim.model, s.data)
        q, qd, tau = s.state()
        expected = torque(sim.unit, q_c, qd_c, q, qd)
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)
        assert np.any(np.abs(tau) == sim.unit.tau_max)  # some saturate: the limit is exercised


def test_cascade_algebra():
    unit = PositionControlUnit(np.array([400.0]), np.array([12.0]), np.array([1e6]))
    e, de = np.array([0.01]), np.array([0.2])
    # unsaturated: tau = kp e + kv de, position loop gain kp/kv
    assert torque(unit, e, de, np.zeros(1), np.zeros(1))[0] == pytest.approx(400 * 0.01 + 12 * 0.2)
    assert unit.position_gain[0] == pytest.approx(400 / 12)
    assert mujoco_ctrl(unit, np.array([0.5]), np.array([1.0]))[0] == pytest.approx(0.5 + 12 / 400)
    with pytest.raises(ValueError):
        PositionControlUnit(np.array([1.0]), np.array([-1.0]), np.array([1.0]))
    with pytest.raises(KeyError):
        from_params(["a"], {})


def test_static_stiffness_is_kp(profile, sim):
    i = sim.index(PAN)
    kp = profile.actuators[PAN].kp_position
    s = _settled(sim)
    q0 = s.state()[0][i]
    load = 2.0  # N m, below the torque limit
    s.data.qfrc_applied[sim.dof_adr[i]] = load
    s.advance(3000)
    q, qd, tau = s.state()
    assert q[i] - q0 == pytest.approx(sim.unit.subset([i]).static_deflection(load)[0], rel=0.02)
    assert q[i] - q0 == pytest.approx(load / kp, rel=0.02)
    assert tau[i] == pytest.approx(-load, rel=0.02)


def _step_analytic(t: np.ndarray, step: float, wn: float, zeta: float) -> np.ndarray:
    if zeta < 1:
        wd = wn * np.sqrt(1 - zeta ** 2)
        return step * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta ** 2) * np.sin(wd * t)))
    r1 = -wn * (zeta - np.sqrt(zeta ** 2 - 1))
    r2 = -wn * (zeta + np.sqrt(zeta ** 2 - 1))
    return step * (1 + (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r1 - r2))


def _settled_with_inertia(sim, i: int):
    """The settled sim and joint ``i``'s diagonal entry of the joint-space inertia there."""
    s = _settled(sim)
    M = np.zeros((sim.model.nv, sim.model.nv))
    mujoco.mj_fullM(sim.model, s.data, M)
    return s, M[sim.dof_adr[i], sim.dof_adr[i]]


def test_step_response_is_the_second_order_law(profile, sim):
    i = sim.index(PAN)
    a = profile.actuators[PAN]
    s, inertia = _settled_with_inertia(sim, i)
    wn, zeta = closed_loop(a.kp_position, a.kv_velocity, inertia)
    q0 = s.state()[0]
    step = 0.02  # kp * step < torque limit: linear regime
    target = sim.reference.copy()
    target[i] += step
    s.set_targets(target, np.zeros(len(sim.joints)))
    ys = []
    for _ in range(600):
        s.advance(1)
        ys.append(s.state()[0][i] - q0[i])
    t = np.arange(1, 601) * s.dt
    expected = _step_analytic(t, step, wn, zeta)
    assert np.max(np.abs(np.array(ys) - expected)) < 0.02 * step
    assert ys[-1] == pytest.approx(step, rel=0.01)


def test_velocity_feedforward_removes_the_ramp_lag(profile, sim):
    i = sim.index(PAN)
    a = profile.actuators[PAN]
    v = 0.5
    lags = {}
    for ff in (False, True):
        s = _settled(sim)
        q_c = sim.reference.copy()
        qd_c = np.zeros(len(sim.joints))
        start = q_c[i]
        for k in range(1, 401):  # 0.4 s ramp, commanded every ms
            q_c[i] = start + v * k * s.dt
            qd_c[i] = v if ff else 0.0
            s.set_targets(q_c, qd_c)
            s.advance(1)
        lags[ff] = q_c[i] - s.state()[0][i]
    assert lags[False] == pytest.approx(a.kv_velocity * v / a.kp_position, rel=0.05)
    assert abs(lags[True]) < 0.05 * lags[False]


def test_torque_limit_saturates_a_large_step(profile, sim):
    i = sim.index(PAN)
    a = profile.actuators[PAN]
    s, inertia = _settled_with_inertia(sim, i)
    target = sim.reference.copy()
    target[i] += 1.0  # kp * 1 rad = 60 N m >> 8 N m limit
    s.set_targets(target, np.zeros(len(sim.joints)))
    s.advance(1)
    q, qd, tau = s.state()
    assert tau[i] == pytest.approx(a.torque_limit)
    assert qd[i] / s.dt == pytest.approx(a.torque_limit / inertia, rel=0.05)  # first-step acceleration
    s.advance(2000)
    assert s.state()[0][i] == pytest.approx(target[i], abs=1e-3)
