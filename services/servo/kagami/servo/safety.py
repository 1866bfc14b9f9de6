"""Saturation and NaN/Inf guards applied before the torque-to-position transformer.

Beyond the paper (safety as a teleoperation user expects): the reference is clamped to the joint
position and velocity limits, the desired torque to the per-joint torque limit, and any
non-finite value makes the servo hold instead of commanding it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Limits:
    """Per-joint limits, arrays of the servo's joint order (radians, rad/s, N·m)."""

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    tau_max: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.q_min)
        for name in ("q_max", "qd_max", "tau_max"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"limits: {name} has {len(getattr(self, name))} entries, expected {n}")
        if np.any(self.q_min > self.q_max):
            raise ValueError("limits: q_min > q_max for some joint")
        if np.any(self.qd_max <= 0) or np.any(self.tau_max <= 0):
            raise ValueError("limits: velocity and torque limits must be positive")


def all_finite(*arrays: np.ndarray | None) -> bool:
    """True when every given array holds only finite numbers (None entries are skipped)."""
    return all(a is None or bool(np.all(np.isfinite(a))) for a in arrays)


def clamp_reference(limits: Limits, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Clamp a reference to the position and velocity limits; returns (q, qd, clamped joint count).

    At a position limit the reference velocity pointing further out is zeroed, so the servo never
    drives a joint into its stop.
    """
    qc = np.clip(q, limits.q_min, limits.q_max)
    qdc = np.clip(qd, -limits.qd_max, limits.qd_max)
    at_min = (qc <= limits.q_min) & (qdc < 0)
    at_max = (qc >= limits.q_max) & (qdc > 0)
    qdc = np.where(at_min | at_max, 0.0, qdc)
    clamped = int(np.count_nonzero((qc != q) | (qdc != qd)))
    return qc, qdc, clamped


def slew_limit(q: np.ndarray, prev: np.ndarray | None, max_step: np.ndarray) -> tuple[np.ndarray, int]:
    """Bound the reference's change since the previous tick to ``max_step`` per joint (the velocity
    limit times the time since that tick); returns (q, limited joint count).

    A reference that teleports (keypoints jumping between frames, measured: a 0.33 rad step of the
    command in one tick through the whole chain) is followed at the velocity limit instead: the
    tracking error, and with it the torque and the command, stay continuous.
    """
    if prev is None:
        return q, 0
    out = np.clip(q, prev - max_step, prev + max_step)
    return out, int(np.count_nonzero(out != q))


def saturate_torque(limits: Limits, tau: np.ndarray) -> tuple[np.ndarray, int]:
    """Clamp the desired torque to ±tau_max; returns (tau, saturated joint count)."""
    out = np.clip(tau, -limits.tau_max, limits.tau_max)
    return out, int(np.count_nonzero(out != tau))


def bound_acceleration(qdd: np.ndarray, acc_max: float) -> tuple[np.ndarray, int]:
    """Bound the reference acceleration feed-forward q̈_r of Eq. 21 to ±acc_max (rad/s²); returns
    (q̈_r, bounded joint count).

    Retargeting derives q̈_r as a second difference of its 200 Hz IK output; a frame superseded
    under load, or a closed-loop IK catch-up step, makes it jump by hundreds of rad/s² for one tick
    (measured up to 4900 rad/s², while the operator's motion over 20 ms windows stays below
    ~40 rad/s² p99). Fed to Eq. 20 such a spike is a torque step of Ĥ q̈_r (28 N·m on the shoulder),
    which the robot delivers and the observer's sampling turns into residual; the PD part of Eq. 21
    tracks the bounded remainder.
    """
    if not acc_max > 0:
        return qdd, 0
    out = np.clip(qdd, -acc_max, acc_max)
    return out, int(np.count_nonzero(out != qdd))


def at_mechanical_stop(q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, tolerance: float) -> np.ndarray:
    """Joints within ``tolerance`` of (or past) their hard position limits: resting against the
    stop, whose reaction torque the momentum observer sees as an external torque on that joint."""
    return (q <= q_min + tolerance) | (q >= q_max - tolerance)
