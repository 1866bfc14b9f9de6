"""Link poses of the robot for a joint state: Pinocchio forward kinematics of the visual geometry,
for drawing (the console's viser scene, the recorder's rerun entities).

Computing every visual geometry's world placement directly (FK + geometry placements, a few µs) is
what lets a viewer move one frame per geometry at 30 Hz (viser's URDF helper takes ~16 ms per update
on Talos). Joint names come from the message; names the model does not know are reported, never
guessed; joints absent from a message keep their base value (the reference posture by default).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import RobotModel


@dataclass(frozen=True)
class JointMap:
    """Where each named 1-DoF joint lives in q (revolute/prismatic: nq 1; continuous: cos/sin)."""

    idx_q: dict[str, int]
    nq: dict[str, int]


def joint_map(model: pin.Model) -> JointMap:
    idx, nq = {}, {}
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nv != 1:
            continue  # free-flyer or other multi-DoF joints are not commanded by name
        idx[model.names[j]] = joint.idx_q
        nq[model.names[j]] = joint.nq
    return JointMap(idx, nq)


def pose7(placement: pin.SE3) -> np.ndarray:
    """[w, x, y, z, px, py, pz] of an SE3."""
    quat = pin.Quaternion(placement.rotation)
    return np.array([quat.w, quat.x, quat.y, quat.z, *placement.translation])


class RobotPoser:
    """Forward kinematics of one robot model and its visual geometry."""

    def __init__(self, model: pin.Model, visual: pin.GeometryModel, q_base: np.ndarray | None = None) -> None:
        self.model = model
        self.visual = visual
        self.data = model.createData()
        self.vdata = pin.GeometryData(visual)
        self.joints = joint_map(model)
        self.q0 = pin.neutral(model) if q_base is None else np.asarray(q_base, float).copy()
        """Values of joints a message does not name (the profile's reference posture)."""
        self.names = tuple(g.name for g in visual.geometryObjects)
        self.links = tuple(model.frames[g.parentFrame].name for g in visual.geometryObjects)

    @staticmethod
    def of(robot: RobotModel) -> RobotPoser:
        """The poser of a reduced model, unnamed joints at its reference posture."""
        return RobotPoser(robot.model, robot.visual_model, q_base=robot.q_reference)

    def configuration(self, names: Sequence[str], q: Sequence[float],
                      base: np.ndarray | None = None) -> tuple[np.ndarray, tuple[str, ...]]:
        """Full q from named joint values over ``base`` (default :attr:`q0`), and the names the model lacks."""
        full = (self.q0 if base is None else base).copy()
        unknown = []
        for name, value in zip(names, q):
            i = self.joints.idx_q.get(name)
            if i is None:
                unknown.append(name)
            elif self.joints.nq[name] == 2:
                full[i], full[i + 1] = np.cos(value), np.sin(value)
            else:
                full[i] = value
        return full, tuple(unknown)

    def geometry_placements(self, q: np.ndarray) -> list[pin.SE3]:
        """World placement of every visual geometry (in :attr:`names` order)."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.visual, self.vdata)
        return list(self.vdata.oMg)

    def placements(self, q: np.ndarray) -> np.ndarray:
        """(G, 7) world placement [wxyz, xyz] of every visual geometry."""
        return np.array([pose7(p) for p in self.geometry_placements(q)]).reshape(-1, 7)

    def link_positions(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World position of every frame (link) by name."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return {f.name: self.data.oMf[i].translation.copy() for i, f in enumerate(self.model.frames)}

    def extent(self) -> tuple[float, float]:
        """(ground z, height) of the robot at the neutral posture: lowest and highest frame."""
        z = np.array([p[2] for p in self.link_positions(self.q0).values()])
        return float(z.min()), float(z.max() - z.min())
