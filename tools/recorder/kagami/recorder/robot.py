"""The robot posed over time in a recording: one mesh entity per visual geometry of the profile's
URDF, moved by forward kinematics of each JointState (pure: no Zenoh)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import rerun as rr

from kagami.protocol import JointState
from kagami.retarget.model import RobotModel

MESH_SUFFIXES = (".stl", ".obj", ".glb", ".gltf")


@dataclass
class RobotPoser:
    robot: RobotModel

    def __post_init__(self) -> None:
        self.data = self.robot.model.createData()
        self.vdata = pin.GeometryData(self.robot.visual_model)
        self.q = self.robot.q_reference.copy()
        self.meshes = [g for g in self.robot.visual_model.geometryObjects
                       if Path(g.meshPath).suffix.lower() in MESH_SUFFIXES and Path(g.meshPath).exists()]
        self._index = {name: self.robot.idx_q(name) for name in self.robot.profile.active_joints}

    def static_logs(self) -> list[tuple[str, object]]:
        """Mesh assets, logged once as static data."""
        return [(f"robot/{g.name}", rr.Asset3D(path=g.meshPath)) for g in self.meshes]

    def pose_logs(self, state: JointState) -> list[tuple[str, object]]:
        """One transform per mesh for this joint state (unknown joint names are ignored)."""
        for name, value in zip(state.names, state.q):
            i = self._index.get(name)
            if i is not None:
                self.q[i] = value
        pin.framesForwardKinematics(self.robot.model, self.data, self.q)
        pin.updateGeometryPlacements(self.robot.model, self.data, self.robot.visual_model, self.vdata)
        out = []
        for g in self.meshes:
            oMg = self.vdata.oMg[self.robot.visual_model.getGeometryId(g.name)]
            out.append((f"robot/{g.name}", rr.Transform3D(translation=np.asarray(oMg.translation),
                                                          mat3x3=np.asarray(oMg.rotation),
                                                          scale=np.asarray(g.meshScale))))
        return out
