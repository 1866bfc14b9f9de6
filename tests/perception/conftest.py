"""Fixtures of the perception tests: a BVH skeleton with known geometry."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from kagami.perception import bvh


def _bandai_tpose(yaw_deg: float = 0.0, shift=(0.0, 0.0), frames: int = 2) -> bvh.Clip:
    """A Bandai-named skeleton (cm, 6 channels per joint) facing file +Z with its left on +X."""
    spec = [  # name, parent, position (cm, relative to parent, unrotated)
        ("joint_Root", None, (shift[0], 0.0, shift[1])), ("Hips", "joint_Root", (0.0, 95.0, 0.0)),
        ("Spine", "Hips", (0.0, 15.0, 0.0)), ("Chest", "Spine", (0.0, 15.0, 0.0)),
        ("Neck", "Chest", (0.0, 20.0, 0.0)), ("Head", "Neck", (0.0, 10.0, 0.0)),
        ("Shoulder_L", "Chest", (5.0, 15.0, 0.0)), ("UpperArm_L", "Shoulder_L", (12.0, 0.0, 0.0)),
        ("LowerArm_L", "UpperArm_L", (28.0, 0.0, 0.0)), ("Hand_L", "LowerArm_L", (25.0, 0.0, 0.0)),
        ("Shoulder_R", "Chest", (-5.0, 15.0, 0.0)), ("UpperArm_R", "Shoulder_R", (-12.0, 0.0, 0.0)),
        ("LowerArm_R", "UpperArm_R", (-28.0, 0.0, 0.0)), ("Hand_R", "LowerArm_R", (-25.0, 0.0, 0.0)),
        ("UpperLeg_L", "Hips", (9.0, -5.0, 0.0)), ("LowerLeg_L", "UpperLeg_L", (0.0, -42.0, 0.0)),
        ("Foot_L", "LowerLeg_L", (0.0, -40.0, 0.0)), ("Toes_L", "Foot_L", (0.0, -8.0, 14.0)),
        ("UpperLeg_R", "Hips", (-9.0, -5.0, 0.0)), ("LowerLeg_R", "UpperLeg_R", (0.0, -42.0, 0.0)),
        ("Foot_R", "LowerLeg_R", (0.0, -40.0, 0.0)), ("Toes_R", "Foot_R", (0.0, -8.0, 14.0)),
    ]
    names = [s[0] for s in spec]
    ch = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    joints, row = [], []
    for name, parent, pos in spec:
        joints.append(bvh.Joint(name, names.index(parent) if parent else -1, pos, ch))
        row += list(pos) + [0.0, 0.0, yaw_deg if parent is None else 0.0]
    clip = bvh.Clip(tuple(joints), np.array([row] * frames), 1 / 30, 0.01, "bandai")
    return bvh.parse_bvh(bvh.format_bvh(clip))



@pytest.fixture
def bandai_tpose() -> Callable[..., bvh.Clip]:
    """Factory: ``bandai_tpose(yaw_deg, shift, frames)`` -> a parsed Bandai-named T-pose clip."""
    return _bandai_tpose
