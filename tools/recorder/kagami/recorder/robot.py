"""The robot posed over time in a recording: one mesh entity per visual geometry of the profile's
URDF, moved by forward kinematics of each JointState (:class:`kagami.robot.RobotPoser`; pure: no
Zenoh)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from kagami.protocol import JointState
from kagami.robot import RobotPoser
from kagami.robot.model import RobotModel

MESH_SUFFIXES = (".stl", ".obj", ".glb", ".gltf")


class RecordedRobot:
    """The robot's meshes as rerun entities; joints a state does not name keep their last value."""

    def __init__(self, robot: RobotModel) -> None:
        self.poser = RobotPoser.of(robot)
        self.q = robot.q_reference.copy()
        self.meshes = [(i, g) for i, g in enumerate(robot.visual_model.geometryObjects)
                       if Path(g.meshPath).suffix.lower() in MESH_SUFFIXES and Path(g.meshPath).exists()]

    def static_logs(self) -> list[tuple[str, object]]:
        """Mesh assets, logged once as static data."""
        return [(f"robot/{g.name}", rr.Asset3D(path=g.meshPath)) for _, g in self.meshes]

    def pose_logs(self, state: JointState) -> list[tuple[str, object]]:
        """One transform per mesh for this joint state (unknown joint names are ignored)."""
        self.q, _ = self.poser.configuration(state.names, state.q, base=self.q)
        placements = self.poser.geometry_placements(self.q)
        out = []
        for i, g in self.meshes:
            oMg = placements[i]
            out.append((f"robot/{g.name}", rr.Transform3D(translation=np.asarray(oMg.translation),
                                                          mat3x3=np.asarray(oMg.rotation),
                                                          scale=np.asarray(g.meshScale))))
        return out
