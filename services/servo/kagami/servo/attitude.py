"""The torso's orientation from its IMU: a Mahony complementary filter (paper Sec. VII, Fig. 5: "a
gyro on the torso", filtered, gives the torso's absolute orientation for the balance controller
and the upper body's gravity compensation).

Pure functions over :class:`Attitude` (no Zenoh, no state of their own). Conventions: ``quat`` is
(w, x, y, z) and rotates IMU-frame vectors into the world (z up); the gyro reads the IMU frame's
angular velocity ``omega`` (rad/s) plus a bias, the accelerometer the specific force ``f``
(m/s^2, +g up at rest), both in the IMU frame (:class:`kagami.protocol.Imu`).

One step of :func:`update` (Mahony, Hamel & Pflimlin 2008, "explicit complementary filter"):

```
v   = R(q)^T e_z                        estimated up direction, IMU frame
e   = (f / |f|) x v                     tilt error seen by the accelerometer
w   = max(0, 1 - ||f| - g| / gate)      trust the accelerometer only near 1 g
b  <- b - ki w e dt                     gyro bias estimate (integral term)
u   = omega_meas - b + kp w e           corrected rate
q  <- q (x) exp(u dt / 2)               exact integration over the sample interval
```

The accelerometer's correction acts below ``kp`` rad/s, the gyro above: a slow ``kp`` rejects the
torso's own accelerations (a push, a lean) but leaves the gyro bias to the integral, so start from
:func:`at_rest` (the robot standing still: tilt from the mean specific force, bias from the mean
rate). Yaw is not observable without a magnetometer: it is integrated from the gyro and drifts;
:func:`tilt_error` compares only what is observable (the direction of gravity).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GRAVITY = 9.81
"""m/s^2."""


@dataclass(frozen=True)
class AttitudeGains:
    """The filter's gains (module doc)."""

    kp: float = field(default=0.3, metadata={"help": "accelerometer correction gain (crossover), rad/s"})
    ki: float = field(default=0.01, metadata={"help": "gyro bias integral gain, 1/s^2"})
    gate: float = field(default=1.5, metadata={"help": "specific-force deviation from 1 g that mutes the "
                                                       "accelerometer, m/s^2"})
    bias_max: float = field(default=0.05, metadata={"help": "gyro bias estimate bound per axis, rad/s"})

    def __post_init__(self) -> None:
        values = (self.kp, self.ki, self.gate, self.bias_max)
        if not all(np.isfinite(values)) or min(values) < 0 or not self.gate > 0:
            raise ValueError("attitude gains must be finite and >= 0 (gate > 0)")


@dataclass(frozen=True, eq=False)
class Attitude:
    """The estimate: orientation (w, x, y, z; IMU frame -> world), the gyro bias (rad/s, estimated
    on line) and the accelerometer bias (m/s^2, from a level calibration, :func:`at_rest`; constant)."""

    quat: np.ndarray
    bias: np.ndarray
    accel_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation matrix of :attr:`quat`."""
        return quat_to_matrix(self.quat)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(q, float)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a (x) b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def quat_exp(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation vector ``rotvec`` (axis x angle, rad)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.array([1.0, *(0.5 * np.asarray(rotvec, float))]) / np.sqrt(1.0 + 0.25 * angle * angle)
    return np.array([np.cos(angle / 2), *(np.sin(angle / 2) / angle * np.asarray(rotvec, float))])


def _checked(name: str, v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    return v


def level_quat(accel: np.ndarray) -> np.ndarray:
    """The orientation (zero yaw) whose up direction in the IMU frame is ``accel``'s: the shortest
    rotation taking the measured up vector onto the world's z (ValueError for a zero reading)."""
    f = _checked("accel", accel)
    n = float(np.linalg.norm(f))
    if not n > 0.1 * GRAVITY:
        raise ValueError(f"specific force {n:.3f} m/s^2 is not gravity: the IMU is falling or broken")
    up = f / n
    axis = np.cross(up, [0.0, 0.0, 1.0])
    s, c = float(np.linalg.norm(axis)), float(up[2])
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    return quat_exp(axis / s * np.arctan2(s, c))


def at_rest(gyro: np.ndarray, accel: np.ndarray, rest: np.ndarray | None = None) -> Attitude:
    """The estimate from samples (N x 3 each) taken standing still: gyro bias = the mean rate (the
    robot is not turning); orientation: the tilt of the mean specific force, yaw 0.

    ``rest`` (a quaternion or 3x3 rotation, IMU frame -> world), the orientation known while the
    samples were taken (level calibration: the robot standing on a level floor, its torso's
    orientation from the leg kinematics), also calibrates the accelerometer: its bias = mean
    specific force - R^T g e_z. Without it the accelerometer's bias b_a stays in the estimate as a
    tilt error of about |b_a, horizontal| / g (0.05 m/s^2: 0.3 deg)."""
    g, a = np.atleast_2d(np.asarray(gyro, float)), np.atleast_2d(np.asarray(accel, float))
    if len(g) == 0 or g.shape[1:] != (3,) or a.shape[1:] != (3,) or len(a) == 0:
        raise ValueError("at_rest needs N x 3 gyro and accelerometer samples")
    f, bias = _checked("accel", a.mean(axis=0)), _checked("gyro", g.mean(axis=0))
    if rest is None:
        return Attitude(level_quat(f), bias)
    r = np.asarray(rest, float)
    quat = matrix_to_quat(r) if r.shape == (3, 3) else r / np.linalg.norm(r)
    accel_bias = f - GRAVITY * up_in_frame(quat)
    if np.linalg.norm(accel_bias) > 0.1 * GRAVITY:
        raise ValueError(f"level calibration: the accelerometer is {np.linalg.norm(accel_bias):.2f} m/s^2 "
                         "off gravity at the given rest orientation (moving, or the orientation is wrong)")
    return Attitude(quat, bias, accel_bias)


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z, w >= 0) of a 3x3 rotation matrix (Shepperd's method)."""
    m = np.asarray(r, float)
    t = np.trace(m)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1e-300, 1.0 + m[i, i] - m[j, j] - m[k, k]))
        q = np.zeros(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q = q / np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def update(att: Attitude, gyro: np.ndarray, accel: np.ndarray, dt: float,
           gains: AttitudeGains = AttitudeGains()) -> Attitude:
    """One filter step over a sample interval ``dt`` s (module doc; ValueError on bad input, the
    estimate unchanged is the caller's safe choice)."""
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"sample interval must be positive, got {dt}")
    omega, f = _checked("gyro", gyro), _checked("accel", accel) - att.accel_bias
    v = quat_to_matrix(att.quat)[2]  # R^T e_z: the world's up axis in the IMU frame
    n = float(np.linalg.norm(f))
    weight = max(0.0, 1.0 - abs(n - GRAVITY) / gains.gate) if n > 0 else 0.0
    e = np.cross(f / n, v) * weight if weight > 0 else np.zeros(3)
    bias = np.clip(att.bias - gains.ki * e * dt, -gains.bias_max, gains.bias_max)
    u = omega - bias + gains.kp * e
    q = quat_mul(att.quat, quat_exp(u * dt))
    return Attitude(q / np.linalg.norm(q), bias, att.accel_bias)


def up_in_frame(quat: np.ndarray) -> np.ndarray:
    """The world's up axis in the IMU frame (what the orientation says about gravity)."""
    return quat_to_matrix(quat)[2]


def tilt_error(estimate: np.ndarray, truth: np.ndarray) -> float:
    """rad between the up directions of two orientations given as quaternions or 3x3 rotation
    matrices (IMU frame -> world): the orientation error without its unobservable yaw."""
    a, b = (np.asarray(r, float) for r in (estimate, truth))
    ua = a[2] if a.shape == (3, 3) else up_in_frame(a)
    ub = b[2] if b.shape == (3, 3) else up_in_frame(b)
    return float(np.arctan2(np.linalg.norm(np.cross(ua, ub)), float(ua @ ub)))


def tilt(quat: np.ndarray) -> float:
    """rad between the IMU's z axis and the world's up axis."""
    return float(np.arccos(np.clip(quat_to_matrix(quat)[2, 2], -1.0, 1.0)))
