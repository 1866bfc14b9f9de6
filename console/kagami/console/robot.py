"""The robot as the console draws it: the profile's reduced model, its visual meshes, and the
retarget descriptor maps (the same model and scaling the retarget service uses)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kagami.robot import DescriptorMap, RobotPoser, build_maps, build_model, load_profile

from .meshes import PartMesh, load_parts


@dataclass(frozen=True, eq=False)
class ConsoleRobot:
    name: str
    poser: RobotPoser
    parts: list[PartMesh]
    mesh_errors: list[str]
    maps: dict[str, DescriptorMap]
    q_reference: np.ndarray
    reference_joints: tuple[str, ...]


def load_robot(profile_name: str) -> ConsoleRobot:
    """Load a robot profile (name or path); raises ``ProfileError`` (a ValueError) when it cannot."""
    profile = load_profile(profile_name)
    rm = build_model(profile)
    poser = RobotPoser.of(rm)
    parts, errors = load_parts(rm.visual_model)
    frames = poser.link_positions(rm.q_reference)
    maps = build_maps(profile, frames)
    return ConsoleRobot(profile.name, poser, parts, errors, maps, np.asarray(rm.q_reference, float),
                        profile.reference_joints)
