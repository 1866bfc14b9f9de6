"""Where a gripper holds an object: the point between its opposed fingertips (for tests and
scripted operators; world frame = robot base frame).

Talos' gripper has two fingertips on one side (``fingertip_1``, ``fingertip_2``) and one opposed
(``fingertip_3``): :data:`TALOS_RIGHT` names them. The pinch point is the midpoint between the
pair's and the opposed tip's hull centres, moved ``depth`` towards the finger ends along the
gripper axis (from the gripper base through that midpoint, made orthogonal to the closing
direction). With the fingers open, 2.5 cm deep fits the scene's 6 cm ball with about 1.6 cm of
clearance on each side (measured with ``mj_geomDistance``).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class Pinch:
    """Geoms of the fingertips (``pair`` against ``opposed``) and the gripper's base body."""

    pair: tuple[str, str]
    opposed: str
    base: str
    depth: float = 0.025


TALOS_RIGHT = Pinch(("gripper_right_fingertip_1_link/0", "gripper_right_fingertip_2_link/0"),
                    "gripper_right_fingertip_3_link/0", "gripper_right_base_link")


def pinch_point(model: mujoco.MjModel, data: mujoco.MjData, pinch: Pinch = TALOS_RIGHT) -> np.ndarray:
    """World position of the pinch point at ``data``'s kinematics (``mj_kinematics`` done)."""
    a, b = (data.geom_xpos[model.geom(n).id] for n in pinch.pair)
    pair = (a + b) / 2
    opposed = data.geom_xpos[model.geom(pinch.opposed).id]
    mid = (pair + opposed) / 2
    across = (opposed - pair) / np.linalg.norm(opposed - pair)
    axis = mid - data.xpos[model.body(pinch.base).id]
    axis = axis - (axis @ across) * across
    return mid + pinch.depth * axis / np.linalg.norm(axis)
