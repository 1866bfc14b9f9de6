"""The floating-base sim (``--base floating``): Talos on its own feet (free joint, leg units, floor)
and the torso IMU (MuJoCo gyro + accelerometer plus the noise and bias of :mod:`kagami.sim.imu`).

Real MuJoCo model of the shipped Talos profile; the SimCore is driven with a test clock.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from kagami.protocol import ExternalWrench, Header, Imu
from kagami.robot import load_profile
from kagami.sim.core import SimCore, SimSettings
from kagami.sim.imu import ImuNoise
from kagami.sim.model import FREE_JOINT, IMU_LINK, build_model
from kagami.sim.physics import Simulator
from kagami.sim.scene import sole_height

T0 = 100_000_000_000
TICK = 5_000_000
"""ns: one tick at the default 200 Hz."""


@pytest.fixture(scope="module")
def profile():
    return load_profile("talos")


@pytest.fixture(scope="module")
def floating(profile):
    return build_model(profile, base="floating")


def _ticks(core: SimCore, n: int, start: int) -> list:
    return [core.tick(start + k * TICK) for k in range(n)]


def _pelvis(core: SimCore) -> tuple[np.ndarray, float]:
    """Base position (m) and tilt (deg: angle between its z axis and the world's)."""
    d = core.sim.data
    b = core.model.model.body("base_link").id
    return d.xpos[b].copy(), float(np.degrees(np.arccos(np.clip(d.xmat[b][8], -1.0, 1.0))))


def test_floating_model_has_a_free_base_leg_units_a_floor_and_an_imu(profile, floating):
    m = floating.model
    free = m.joint(FREE_JOINT)
    assert free.type[0] == mujoco.mjtJoint.mjJNT_FREE and m.body(int(free.bodyid[0])).name == "base_link"
    legs = tuple(profile.locked_joints)
    assert len(legs) == 12 and floating.joints == tuple(profile.active_joints) + legs
    assert m.nu == len(floating.joints)
    for name, value in profile.locked_joints.items():
        i = floating.index(name)
        assert floating.reference[i] == pytest.approx(value)  # legs start at the half-sitting angles
        a = profile.actuators[name]
        assert m.actuator(name).gainprm[0] == pytest.approx(a.kp_position)
        assert tuple(m.actuator(name).forcerange) == pytest.approx((-a.torque_limit, a.torque_limit))
    assert floating.imu is not None and floating.imu.link == IMU_LINK
    assert m.site_bodyid[floating.imu.site] == m.body(IMU_LINK).id
    assert floating.locked == {} and floating.base == "floating"
    # the floor is at the soles: their lowest vertex touches it at the start posture
    data = floating.initial_data()
    assert data.qpos[m.jnt_qposadr[free.id]:][:7] == pytest.approx([0, 0, 0, 1, 0, 0, 0])
    floor = m.geom("floor")
    assert float(floor.pos[2]) == pytest.approx(sole_height(_spec(profile), profile.locked_joints), abs=1e-9)
    assert float(floor.pos[2]) < -0.9  # about a metre below the pelvis


def _spec(profile):
    from kagami.sim.model import robot_spec

    return robot_spec(profile, "floating")


def test_fixed_base_stays_the_default(profile):
    fixed = build_model(profile)
    assert fixed.base == "fixed" and fixed.imu is None and fixed.joints == tuple(profile.active_joints)
    assert mujoco.mj_name2id(fixed.model, mujoco.mjtObj.mjOBJ_JOINT, FREE_JOINT) == -1
    core = SimCore(fixed)
    assert core.tick(T0).imu is None


def test_floating_talos_stands_on_the_floor_holding_its_posture(floating):
    """Three simulated seconds with no command: the leg units hold half-sitting on the floor.
    Measured (MuJoCo 4.0.1): pelvis 2.4 mm lower, 0.45 deg tilt, 4 mm horizontal drift, knee
    deflection 0.010 rad (the static load over kp); the bounds are loose (5x)."""
    core = SimCore(floating, SimSettings(command_timeout_s=10.0))
    start, _ = _pelvis(core)
    outs = _ticks(core, 600, T0)
    end, tilt = _pelvis(core)
    assert core.sim.time == pytest.approx(3.0, abs=0.01) and core.sim.instabilities == 0
    assert start[2] - end[2] < 0.012  # drop (m)
    assert tilt < 2.5  # deg
    assert np.linalg.norm(end[:2] - start[:2]) < 0.02
    q = outs[-1].state.q
    legs = [floating.index(n) for n in floating.joints if n.startswith("leg_")]
    assert np.abs(q[legs] - floating.reference[legs]).max() < 0.05
    m, d = floating.model, core.sim.data
    floor = m.geom("floor").id
    feet = {m.body(int(m.geom_bodyid[c.geom2 if c.geom1 == floor else c.geom1])).name
            for c in d.contact[:d.ncon] if floor in (c.geom1, c.geom2)}
    assert feet == {"leg_left_6_link", "leg_right_6_link"}  # standing on both soles, nothing else down


@pytest.mark.parametrize("force", [(40.0, 0.0, 0.0), (-40.0, 0.0, 0.0), (0.0, 40.0, 0.0), (0.0, -40.0, 0.0)])
def test_stiff_legs_absorb_a_40_N_push_on_the_torso(floating, force):
    """The issue's push (40 N for 0.2 s on the torso), without a balance controller: the pelvis moves
    and comes back within 10 mm of where it stood within 2 s. Measured: 10-14 mm at most, 1-2.4 mm
    after 2 s (a 100 N push: 72 mm, still standing)."""
    sim = Simulator(floating)
    sim.set_targets(floating.reference, np.zeros(len(floating.joints)))
    sim.advance(1000)
    b = floating.model.body("base_link").id
    start = sim.data.xpos[b].copy()
    sim.push("torso_2_link", np.array(force), np.zeros(3), 0.2)
    moved = 0.0
    for _ in range(200):
        sim.advance(10)
        moved = max(moved, float(np.linalg.norm(sim.data.xpos[b] - start)))
    assert moved > 0.003  # the push did push
    assert np.linalg.norm(sim.data.xpos[b] - start) < 0.010
    assert sim.data.xmat[b][8] > np.cos(np.radians(2.5)) and sim.instabilities == 0


def _truth(sim) -> tuple[np.ndarray, np.ndarray]:
    """The IMU site's angular velocity and specific force in its own frame, from MuJoCo's state
    (``mj_objectVelocity`` / ``mj_objectAcceleration``, local frame), not from its sensors."""
    m, d, site = sim.model, sim.data, sim.sim.imu.site
    vel, acc = np.zeros(6), np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, vel, 1)
    mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_SITE, site, acc, 1)
    return vel[:3], acc[3:]


def test_ideal_imu_reads_mujocos_ground_truth_averaged_over_its_interval(floating):
    """The noiseless sample is the mean, over the physics steps since the previous sample, of the
    site's true angular velocity and specific force; it sees a push on the torso."""
    sim = Simulator(floating)
    sim.set_targets(floating.reference, np.zeros(len(floating.joints)))
    sim.advance(500)
    sim.imu()  # start a fresh interval
    sim.push("torso_2_link", np.array([40.0, 0.0, 0.0]), np.zeros(3), 0.2)
    peak = 0.0
    for _ in range(100):  # 0.5 s in 5-step samples
        truth = [_truth(sim) for _ in range(5) if sim.advance(1) is None]
        gyro, accel = sim.imu()
        np.testing.assert_allclose(gyro, np.mean([t[0] for t in truth], axis=0), atol=1e-9)
        np.testing.assert_allclose(accel, np.mean([t[1] for t in truth], axis=0), atol=1e-9)
        peak = max(peak, float(np.abs(gyro).max()))
    assert peak > 0.05  # the push rotates the torso (the comparison is not on zeros)
    sim.advance(2000)
    sim.imu()
    sim.advance(1000)
    _, accel = sim.imu()
    # standing, the accelerometer reads gravity's reaction on average: +9.81 m/s^2 along the world's
    # up axis (over 1 s: the legs keep a 12-20 Hz vibration of about 0.6 m/s^2 RMS, see the README)
    R = sim.data.site_xmat[floating.imu.site].reshape(3, 3)
    np.testing.assert_allclose(R @ accel, [0.0, 0.0, 9.81], atol=0.05)


def _run_with_push(core: SimCore, n: int) -> list:
    """n ticks; a 40 N, 0.2 s push on the torso after 1 s; the IMU sample of each tick."""
    samples = []
    for k in range(n):
        now = T0 + k * TICK
        if k == 200:
            core.handle(ExternalWrench(header=Header(stamp_ns=now, wall_ns=now, source="test", seq=1),
                                       body="torso_2_link", force=[40.0, 0.0, 0.0], duration_s=0.2), now)
        samples.append(core.tick(now).imu)
    return samples


def test_imu_error_is_the_configured_bias_plus_white_noise(floating):
    """Defining property of the error model: measured - true = turn-on bias (+ a slow walk) + white
    noise of standard deviation density / sqrt(sample interval), independent per axis and sample.
    The truth is a twin sim with the ideal sensor (the IMU does not act on the physics)."""
    noise = ImuNoise(gyro_density=2.4e-4, gyro_bias=5e-3, gyro_walk=2e-5, accel_density=2e-3, accel_bias=0.05,
                     imu_seed=7)
    core = SimCore(floating, SimSettings(imu=noise))
    ideal = SimCore(floating, SimSettings(imu=ImuNoise(0.0, 0.0, 0.0, 0.0, 0.0)))
    bias_g, bias_a = core.imu_sensor.bias.gyro.copy(), core.imu_sensor.bias.accel.copy()
    n = 2000
    samples, truth = _run_with_push(core, n), _run_with_push(ideal, n)
    assert core.sim.data.qpos == pytest.approx(ideal.sim.data.qpos, abs=1e-12)  # twins indeed
    err_g = np.array([s.gyro for s in samples]) - np.array([t.gyro for t in truth])
    err_a = np.array([s.accel for s in samples]) - np.array([t.accel for t in truth])
    dt = TICK / 1e9
    walk = 5 * noise.gyro_walk * np.sqrt(n * dt)  # how far the gyro bias may wander in the run
    for err, bias, density, drift in ((err_g, bias_g, noise.gyro_density, walk),
                                      (err_a, bias_a, noise.accel_density, 0.0)):
        sigma = density / np.sqrt(dt)
        # the mean is the drawn bias (within 5 standard errors, plus the walk for the gyro)
        np.testing.assert_allclose(err.mean(axis=0), bias, rtol=0, atol=5 * sigma / np.sqrt(n) + drift)
        # the spread is the white noise's (chi-square: +-10 % at n = 2000 is beyond 4 sigma)
        std = err.std(axis=0)
        assert np.all(np.abs(std / sigma - 1.0) < 0.1), (std, sigma)
        # white: successive errors uncorrelated
        c = err - err.mean(axis=0)
        lag1 = (c[1:] * c[:-1]).mean(axis=0) / c.var(axis=0)
        assert np.all(np.abs(lag1) < 0.1)
    assert np.abs(bias_g).max() > 1e-4 and np.abs(bias_a).max() > 1e-3  # a real bias was drawn
    again = SimCore(floating, SimSettings(imu=noise))
    np.testing.assert_array_equal(again.imu_sensor.bias.gyro, bias_g)  # the seed fixes the sensor
    msg = samples[-1].message(Header(stamp_ns=T0, wall_ns=T0, source="sim", seq=1))
    assert isinstance(msg, Imu) and msg.frame == IMU_LINK and msg.sample_ns == samples[-1].sample_ns


def test_imu_noise_parameters_are_checked():
    with pytest.raises(ValueError):
        ImuNoise(gyro_density=-1.0)
    with pytest.raises(ValueError):
        ImuNoise(accel_bias=float("nan"))
