"""The largest per-tick step of a stream of joint commands (fault tests and ``bench/faults.py``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from kagami.protocol import JointCommand

if TYPE_CHECKING:
    from kagami.servo.robot import ServoRobot

TICK_NS = 5_000_000
"""The servo's 200 Hz tick."""


def max_step(commands: Sequence[JointCommand], tick_ns: int = TICK_NS) -> float:
    """Largest per-tick change of any joint's position command, rad (a step spanning skipped ticks
    is divided by the ticks it spans)."""
    if len(commands) < 2:
        return 0.0
    pos = np.array([c.position for c in commands])
    stamps = np.array([c.header.stamp_ns for c in commands])
    ticks = np.maximum(1, np.round(np.diff(stamps) / tick_ns))
    return float(np.max(np.abs(np.diff(pos, axis=0)).max(axis=1) / ticks))


def servo_step_bound(robot: ServoRobot, rate_hz: float = 200.0) -> float:
    """The servo's own per-tick bound on its position command (``command_step_scale`` · q̇_max / rate,
    the largest over the robot's joints), rad: no fault may make a command step above it."""
    from kagami.robot import default_params_path
    from kagami.servo.core import CoreConfig
    from kagami.servo.transformer import UnitParams

    qd_max = robot.limits(UnitParams.load(default_params_path(robot.profile.name))).qd_max
    return float(CoreConfig().command_step_scale * np.max(qd_max) / rate_hz) + 1e-9
