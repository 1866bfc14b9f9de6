"""Dynamics of Eqs. 19-20 from Pinocchio against MuJoCo's on the sim's model of the same profile,
and the control law and observer closed around MuJoCo's forward dynamics."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from kagami.servo.control import Gains, computed_torque, resolved_acceleration
from kagami.servo.observer import MomentumObserver
from kagami.servo.robot import ServoRobot
from kagami.sim.model import build_model as build_sim_model


@pytest.fixture(scope="module")
def robot() -> ServoRobot:
    return ServoRobot.load("talos")


@pytest.fixture(scope="module")
def sim(robot):
    """The sim's MuJoCo model without passive losses, actuators or constraints: rigid bodies only."""
    sm = build_sim_model(robot.profile, passive=False, self_collision=False)
    m = sm.model
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT) | int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    return sm


def _maps(robot, sim):
    names = robot.names
    qadr = np.array([sim.qpos_adr[sim.index(n)] for n in names])
    dadr = np.array([sim.dof_adr[sim.index(n)] for n in names])
    return qadr, dadr


def _random_state(robot, rng):
    d = robot.dynamics
    lo, hi = d.q_min, d.q_max
    q = lo + (hi - lo) * rng.uniform(0.1, 0.9, len(lo))
    return q, rng.uniform(-1.5, 1.5, len(lo))


def test_pinocchio_terms_match_mujoco_inverse(robot, sim):
    m = sim.model
    data = mujoco.MjData(m)
    qadr, dadr = _maps(robot, sim)
    assert np.all(m.dof_armature[dadr] == 0), "armature would be a model difference"
    rng = np.random.default_rng(7)
    for _ in range(20):
        q, qd = _random_state(robot, rng)
        qdd = rng.uniform(-3, 3, len(q))
        data.qpos[:] = 0.0
        data.qvel[:] = 0.0
        data.qacc[:] = 0.0
        data.qpos[qadr], data.qvel[dadr], data.qacc[dadr] = q, qd, qdd
        mujoco.mj_inverse(m, data)
        tau_mj = data.qfrc_inverse[dadr].copy()
        bias_mj = data.qfrc_bias[dadr].copy()
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, data, M)
        t = robot.dynamics.terms(q, qd)
        scale = max(1.0, float(np.max(np.abs(tau_mj))))
        np.testing.assert_allclose(t.H, M[np.ix_(dadr, dadr)], atol=1e-6 * max(1.0, np.abs(M).max()))
        np.testing.assert_allclose(t.c + t.g, bias_mj, atol=1e-6 * scale)
        np.testing.assert_allclose(computed_torque(t.H, t.c, t.g, qdd), tau_mj, atol=1e-6 * scale)
        data.qvel[:] = 0.0
        mujoco.mj_inverse(m, data)
        np.testing.assert_allclose(t.g, data.qfrc_bias[dadr], atol=1e-6 * scale)


def _held(robot, sim):
    """MuJoCo dofs the servo does not control (grippers), held still as Pinocchio's model holds them:
    a huge armature makes them immovable while keeping their coupling to the arm exact."""
    _, dadr = _maps(robot, sim)
    other = np.array([i for i in range(sim.model.nv) if i not in set(dadr.tolist())], dtype=int)
    sim.model.dof_armature[other] = 1e9
    return other


def _step(m, data, dadr, tau, held):
    data.qfrc_applied[:] = 0.0
    data.qfrc_applied[dadr] = tau
    mujoco.mj_step(m, data)


def test_computed_torque_gives_critically_damped_error_in_mujoco(robot, sim):
    """With the exact model, e(t) = (e0 + (ė0 + ω e0) t) e^{-ωt}, ω = √k_p (Eqs. 20-22, k_v = 2√k_p)."""
    m = sim.model
    m.opt.timestep = 0.0005
    data = mujoco.MjData(m)
    qadr, dadr = _maps(robot, sim)
    q_r = robot.q_reference
    e0 = np.where(np.arange(len(q_r)) % 2 == 0, 0.05, -0.04)
    data.qpos[qadr] = q_r - e0
    held = _held(robot, sim)
    gains = Gains.critical(100.0)
    w = math.sqrt(gains.kp)
    zero = np.zeros_like(q_r)
    worst = 0.0
    for k in range(1, 1201):  # 0.6 s, torque recomputed every physics step
        q, qd = data.qpos[qadr].copy(), data.qvel[dadr].copy()
        t = robot.dynamics.terms(q, qd)
        tau = computed_torque(t.H, t.c, t.g, resolved_acceleration(gains, q_r, zero, zero, q, qd))
        _step(m, data, dadr, tau, held)
        time = k * m.opt.timestep
        e = q_r - data.qpos[qadr]
        expected = (e0 + w * e0 * time) * math.exp(-w * time)
        worst = max(worst, float(np.max(np.abs(e - expected))))
    assert worst < 2e-3, worst
    assert np.all(np.abs(q_r - data.qpos[qadr]) < 2e-3)


def test_momentum_observer_recovers_external_torque(robot, sim):
    """r → τ_ext through a first-order filter: r(t) ≈ τ_ext (1 − e^{−K t}), sampled at 200 Hz while a
    200 Hz computed-torque controller (torque held between samples, as the robot holds a command)
    resists the push."""
    m = sim.model
    m.opt.timestep = 0.001
    data = mujoco.MjData(m)
    qadr, dadr = _maps(robot, sim)
    n = len(robot.names)
    data.qpos[qadr] = robot.q_reference
    held = _held(robot, sim)
    K = 40.0
    obs = MomentumObserver(n, gain=K)
    tau_ext = np.zeros(n)
    i_sh = robot.names.index("arm_left_2_joint")
    i_el = robot.names.index("arm_left_4_joint")
    gains = Gains.critical(25.0)
    q_r = robot.q_reference
    zero = np.zeros(n)
    tau = np.zeros(n)
    history = []
    for k in range(1000):  # 1 s at 1 kHz physics, observer at 200 Hz on the applied torque
        time = k * 0.001
        q, qd = data.qpos[qadr].copy(), data.qvel[dadr].copy()
        t = robot.dynamics.terms(q, qd, coriolis_matrix=True)
        if k % 5 == 0:  # 200 Hz: the observer samples state and actuator torque, then a new torque
            # is computed and held for the next 5 ms (as the servo's command is held by the robot), so
            # the torque sample is the one of the interval that ends at the sample, as a robot reports it
            r = obs.update(time, t.H, t.C, t.g, qd, tau)
            history.append((time, r.copy()))
            tau = computed_torque(t.H, t.c, t.g, resolved_acceleration(gains, q_r, zero, zero, q, qd))
        tau_ext[:] = 0.0
        if time >= 0.3:
            tau_ext[i_sh], tau_ext[i_el] = 8.0, -3.0
        _step(m, data, dadr, tau + tau_ext, held)
    before = [r for tt, r in history if tt < 0.3]
    assert max(np.max(np.abs(r)) for r in before) < 0.1
    for tt, r in history:
        if tt >= 0.3 + 0.15:  # 6 time constants after the step
            want = np.zeros(n)
            want[i_sh], want[i_el] = 8.0, -3.0
            # 0.35: the held torque steps make the transient's smooth terms change in steps too
            np.testing.assert_allclose(r, want, atol=0.35, err_msg=f"t={tt:.3f}")
    # first-order response: at one time constant after the step, ~63 % of the step
    near = min(history, key=lambda h: abs(h[0] - (0.3 + 1.0 / K)))
    assert 0.5 * 8.0 < near[1][i_sh] < 0.8 * 8.0
