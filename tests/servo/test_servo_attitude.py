"""The torso orientation estimate (kagami.servo.attitude, a Mahony filter): its defining properties
on synthetic signals, then against the floating-base sim's ground truth (real MuJoCo, the sim's IMU
with its noise and bias) while the torso moves and is pushed."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.servo.attitude import (GRAVITY, Attitude, AttitudeGains, at_rest, level_quat, matrix_to_quat, quat_exp,
                                   quat_mul, quat_to_matrix, tilt, tilt_error, update)

DT = 0.005


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def test_quaternion_helpers_agree_with_each_other():
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = _random_rotation(rng)
        R = quat_to_matrix(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        back = matrix_to_quat(R)
        np.testing.assert_allclose(quat_to_matrix(back), R, atol=1e-12)
        v = rng.normal(size=3)
        np.testing.assert_allclose(quat_to_matrix(quat_mul(q, quat_exp(v))), R @ quat_to_matrix(quat_exp(v)), atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(quat_exp([0.0, 0.0, np.pi / 2])) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_level_quat_points_the_measured_up_vector_to_the_world_up_axis():
    rng = np.random.default_rng(2)
    for _ in range(20):
        up = rng.normal(size=3)
        q = level_quat(GRAVITY * up / np.linalg.norm(up))
        np.testing.assert_allclose(quat_to_matrix(q) @ (up / np.linalg.norm(up)), [0, 0, 1], atol=1e-12)
    assert tilt(level_quat([0.0, 0.0, -GRAVITY])) == pytest.approx(np.pi)  # upside down
    with pytest.raises(ValueError):
        level_quat([0.0, 0.0, 0.1])  # free fall: no gravity to level on


def test_without_correction_the_filter_integrates_the_gyro_exactly():
    """kp = ki = 0: the estimate is the product of exp(omega dt), the finite-difference inverse of the
    gyro (a constant rate about a fixed axis for 2 s lands exactly on exp(omega T))."""
    gains = AttitudeGains(kp=0.0, ki=0.0)
    q0 = _random_rotation(np.random.default_rng(3))
    att = Attitude(q0, np.zeros(3))
    omega = np.array([0.3, -0.2, 0.5])
    for _ in range(400):
        att = update(att, omega, [0.0, 0.0, GRAVITY], DT, gains)
    np.testing.assert_allclose(quat_to_matrix(att.quat), quat_to_matrix(q0) @ quat_to_matrix(quat_exp(omega * 2.0)),
                               atol=1e-9)


def test_a_wrong_tilt_decays_at_the_rate_kp_to_the_accelerometers():
    """At rest (gyro 0, specific force g up), a 10 deg tilt error decays like exp(-kp t)."""
    gains = AttitudeGains(kp=0.5, ki=0.0)
    att = Attitude(quat_exp([np.radians(10.0), 0.0, 0.0]), np.zeros(3))
    errors = []
    for _ in range(int(4.0 / DT)):
        att = update(att, np.zeros(3), [0.0, 0.0, GRAVITY], DT, gains)
        errors.append(tilt_error(att.quat, np.array([1.0, 0, 0, 0])))
    # small angles: e(t) = e0 exp(-kp t) (sin e for the cross product: a few % at 10 deg)
    for t in (1.0, 2.0, 4.0):
        assert errors[int(t / DT) - 1] == pytest.approx(np.radians(10.0) * np.exp(-gains.kp * t), rel=0.05)


def test_the_integral_learns_a_constant_gyro_bias():
    gains = AttitudeGains(kp=1.0, ki=0.3)
    bias = np.array([0.01, -0.02, 0.0])
    att = Attitude(np.array([1.0, 0, 0, 0]), np.zeros(3))
    for _ in range(int(40.0 / DT)):
        att = update(att, bias, [0.0, 0.0, GRAVITY], DT, gains)
    np.testing.assert_allclose(att.bias[:2], bias[:2], atol=1e-4)  # roll/pitch rates: observable from gravity
    assert tilt(att.quat) < np.radians(0.01)


def test_accelerations_far_from_1g_do_not_correct_the_estimate():
    gains = AttitudeGains(kp=1.0, ki=0.1, gate=1.5)
    att = Attitude(quat_exp([0.1, 0.0, 0.0]), np.zeros(3))
    after = update(att, np.zeros(3), [0.0, 3.0, 2.0 * GRAVITY], DT, gains)  # a jolt: |f| = 2 g
    np.testing.assert_allclose(after.quat, att.quat, atol=1e-15)
    np.testing.assert_array_equal(after.bias, att.bias)


def test_bad_input_is_a_clear_error():
    att = Attitude(np.array([1.0, 0, 0, 0]), np.zeros(3))
    for gyro, accel, dt in (([np.nan, 0, 0], [0, 0, GRAVITY], DT), ([0, 0, 0], [0, 0], DT),
                            ([0, 0, 0], [0, 0, GRAVITY], 0.0), ([0, 0, 0], [0, 0, np.inf], DT)):
        with pytest.raises(ValueError):
            update(att, gyro, accel, dt)
    with pytest.raises(ValueError):
        AttitudeGains(kp=-1.0)
    with pytest.raises(ValueError):
        at_rest(np.zeros((10, 3)), np.tile([0.0, 0.0, GRAVITY], (10, 1)), rest=quat_exp([0.5, 0.0, 0.0]))


def test_level_calibration_recovers_the_accelerometer_bias():
    rng = np.random.default_rng(4)
    rest = _random_rotation(rng)
    b_a, b_g = np.array([0.04, -0.06, 0.02]), np.array([0.003, 0.001, -0.002])
    f = GRAVITY * quat_to_matrix(rest)[2] + b_a + rng.normal(0, 0.02, (2000, 3))
    g = b_g + rng.normal(0, 0.003, (2000, 3))
    att = at_rest(g, f, rest)
    np.testing.assert_allclose(att.accel_bias, b_a, atol=3e-3)
    np.testing.assert_allclose(att.bias, b_g, atol=3e-4)
    uncal = at_rest(g, f)
    assert tilt_error(uncal.quat, rest) == pytest.approx(np.hypot(*(quat_to_matrix(rest) @ b_a)[:2]) / GRAVITY, rel=0.1)


# ---------------------------------------------------------------- against the sim's ground truth

T0 = 100_000_000_000
TICK = 5_000_000
REST_TICKS = 600
"""3 s standing: the floating base settles for 1.5 s, the next 1.5 s calibrate."""
MOVE_TICKS = 1600
"""8 s of scripted torso motion with three pushes."""


@pytest.fixture(scope="module")
def floating():
    pytest.importorskip("kagami.sim")
    from kagami.robot import load_profile
    from kagami.sim.model import build_model

    return build_model(load_profile("talos"), base="floating")


def _torso_run(floating, seed: int, calibrate: bool) -> tuple[np.ndarray, float, float]:
    """Tilt errors (deg) of the filter fed the sim's noisy IMU at 200 Hz while the torso yaws
    (0.4 rad, 0.3 Hz) and pitches (0.25 rad, 0.5 Hz) and is pushed with 40 N for 0.2 s forward,
    sideways and backward; the largest true tilt (deg) and |accelerometer bias| (m/s^2)."""
    from kagami.protocol import ExternalWrench, Header, JointCommand
    from kagami.sim.core import SimCore, SimSettings
    from kagami.sim.imu import ImuNoise

    core = SimCore(floating, SimSettings(command_timeout_s=100.0, imu=ImuNoise(imu_seed=seed)))
    site, data = floating.imu.site, core.sim.data
    rest = [core.tick(T0 + k * TICK).imu for k in range(REST_TICKS)]
    truth_at_rest = data.site_xmat[site].reshape(3, 3).copy() if calibrate else None
    att = at_rest([s.gyro for s in rest[REST_TICKS // 2:]], [s.accel for s in rest[REST_TICKS // 2:]], truth_at_rest)
    errors, true_tilt, last_ns = [], 0.0, rest[-1].sample_ns
    w1, w2 = 2 * np.pi * 0.3, 2 * np.pi * 0.5
    for k in range(REST_TICKS, REST_TICKS + MOVE_TICKS):
        now, t = T0 + k * TICK, (k - REST_TICKS) * TICK / 1e9
        h = Header(stamp_ns=now, wall_ns=now, source="test", seq=k)
        core.handle(JointCommand(header=h, names=["torso_1_joint", "torso_2_joint"],
                                 position=[0.4 * np.sin(w1 * t), 0.25 * np.sin(w2 * t)],
                                 velocity=[0.4 * w1 * np.cos(w1 * t), 0.25 * w2 * np.cos(w2 * t)]), now)
        push = {400: [40.0, 0, 0], 800: [0, 40.0, 0], 1200: [-40.0, 0, 0]}.get(k - REST_TICKS)
        if push is not None:
            core.handle(ExternalWrench(header=h, body="torso_2_link", force=push, duration_s=0.2), now)
        imu = core.tick(now).imu
        att = update(att, imu.gyro, imu.accel, (imu.sample_ns - last_ns) / 1e9)
        last_ns = imu.sample_ns
        R = data.site_xmat[site].reshape(3, 3)
        errors.append(np.degrees(tilt_error(att.quat, R)))
        true_tilt = max(true_tilt, float(np.degrees(np.arccos(np.clip(R[2, 2], -1, 1)))))
    assert core.sim.instabilities == 0
    return np.array(errors), true_tilt, float(np.linalg.norm(core.imu_sensor.bias.accel))


@pytest.mark.parametrize("seed", [0, 2])
def test_tilt_error_p99_under_1_degree_while_the_torso_moves(floating, seed):
    """Level calibration at rest (the rest orientation given: on the robot, the leg kinematics on a
    level floor; here the sim's ground truth), then the default gains. Measured p99 0.20-0.27 deg
    for seeds 0-2 (true tilt up to 16 deg)."""
    errors, true_tilt, _ = _torso_run(floating, seed, calibrate=True)
    assert true_tilt > 10.0  # the torso really moved
    assert np.percentile(errors, 99) <= 1.0


def test_without_level_calibration_the_accelerometer_bias_sets_the_error(floating):
    """Uncalibrated, the error is about the accelerometer's horizontal bias / g (seed 2: |b_a| =
    0.16 m/s^2, measured p99 1.05 deg; seeds 0, 1: 0.23, 0.66 deg); the filter adds little on top."""
    errors, _, b_a = _torso_run(floating, 2, calibrate=False)
    assert np.percentile(errors, 99) <= np.degrees(b_a / GRAVITY) + 0.3
