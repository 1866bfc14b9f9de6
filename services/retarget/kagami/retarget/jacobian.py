"""Augmented task Jacobian and task velocities of the motion descriptors (paper Eqs. 1-4).

Each descriptor k contributes v_k = [ω_k; ṗ_k] (Eq. 1): three angular rows when it has an
orientation task and three linear rows when it has a position task, both in the robot base frame
(Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian). The rows of all active descriptors are stacked
into v and J (Eqs. 2-4), restricted to the IK joint columns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class TaskRows:
    """One descriptor's share of the stacked task: its robot frame and which parts it has."""

    name: str
    frame_id: int
    position: bool
    orientation: bool
    weight: float = 1.0

    @property
    def size(self) -> int:
        return 3 * (int(self.position) + int(self.orientation))


def forward(model: pin.Model, data: pin.Data, q: np.ndarray) -> None:
    """Forward kinematics, world joint Jacobians and frame placements at q (one call per step)."""
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)


def descriptor_rows(model: pin.Model, data: pin.Data, task: TaskRows) -> list[np.ndarray]:
    """J_k (Eq. 4 block) over every v column: [angular rows] and/or [linear rows] (after :func:`forward`)."""
    full = pin.getFrameJacobian(model, data, task.frame_id, pin.LOCAL_WORLD_ALIGNED)
    return ([full[3:]] if task.orientation else []) + ([full[:3]] if task.position else [])


def task_jacobian(model: pin.Model, data: pin.Data, tasks: list[TaskRows], columns: np.ndarray) -> np.ndarray:
    """The augmented task Jacobian J = [J_1; ...; J_N] (Eq. 4) of ``tasks`` over ``columns``."""
    if not tasks:
        return np.zeros((0, len(columns)))
    return np.concatenate([r for t in tasks for r in descriptor_rows(model, data, t)])[:, columns]


def frame_position(data: pin.Data, frame_id: int) -> np.ndarray:
    return data.oMf[frame_id].translation.copy()


def frame_rotation(data: pin.Data, frame_id: int) -> np.ndarray:
    return data.oMf[frame_id].rotation.copy()


def orientation_error(r_desired: np.ndarray, r_current: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking the current orientation to the desired one (log3)."""
    return np.asarray(pin.log3(r_desired @ r_current.T))
