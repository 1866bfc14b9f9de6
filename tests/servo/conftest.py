"""Fixtures of the servo's closed-loop tests: the real sim process, the servo process, a reference
stream and forward kinematics for hand displacement."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from kagami.protocol import JointState
from kagami.servo.robot import ServoRobot
from support.references import ReferenceStream, Sine, references, talos

__all__ = ["ReferenceStream", "Sine", "references", "talos"]


def state_q(msg: JointState, names: list[str] | tuple[str, ...]) -> np.ndarray:
    ix = [msg.names.index(n) for n in names]
    return np.asarray(msg.q)[ix]


def hand_position(robot: ServoRobot, q: np.ndarray, frame: str = "arm_left_7_link") -> np.ndarray:
    m = robot.model.model
    data = m.createData()
    qf, _ = robot.dynamics.full(q)
    pin.framesForwardKinematics(m, data, qf)
    return data.oMf[m.getFrameId(frame)].translation.copy()
