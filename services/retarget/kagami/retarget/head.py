"""Head pose retargeting (paper Section VI): operator pan/tilt angles to the robot's head joints.

The perception service already turns face-box motion into angles (θ_p = atan(u), θ_t = atan(v));
here each angle is mapped to its joint (``joint = sign * angle``, profile ``[head]``), clamped
``position_margin`` inside the joint limits, and moved toward that goal by at most the joint's
velocity limit times dt. A robot without head joints gets an empty result (head pose ignored).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from kagami.robot import RobotProfile


@dataclass(frozen=True)
class HeadLimits:
    """Per head joint: lower, upper position (rad) and velocity limit (rad/s)."""

    lower: Mapping[str, float]
    upper: Mapping[str, float]
    velocity: Mapping[str, float]


def head_goal(profile: RobotProfile, limits: HeadLimits, pan: float, tilt: float) -> dict[str, float]:
    """Joint goals for operator angles (pan > 0 left, tilt > 0 up), clamped inside the limits."""
    head = profile.head_joints
    margin = profile.position_margin
    out = {}
    for joint, sign, angle in ((head.pan, head.pan_sign, pan), (head.tilt, head.tilt_sign, tilt)):
        if joint is None:
            continue
        lo, hi = limits.lower[joint] + margin, limits.upper[joint] - margin
        out[joint] = min(hi, max(lo, sign * angle))
    return out


def head_step(current: Mapping[str, float], goal: Mapping[str, float], limits: HeadLimits,
              dt: float) -> dict[str, float]:
    """Move each head joint from ``current`` toward ``goal`` by at most velocity limit × dt."""
    out = {}
    for joint, target in goal.items():
        q = current[joint]
        step = limits.velocity[joint] * dt
        out[joint] = q + min(step, max(-step, target - q))
    return out
