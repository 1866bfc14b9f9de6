"""Link poses of the robot for a joint state: Pinocchio forward kinematics of the visual geometry.

viser's URDF helper is too slow for 30 Hz on Talos (~16 ms per update), so the console computes
every visual geometry's world placement itself (FK + geometry placements, a few µs) and moves one
scene frame per geometry. Joint names come from the message; names the model does not know are
counted, never guessed; joints absent from a message keep their neutral value.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin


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

    def configuration(self, names: Sequence[str], q: Sequence[float],
                      base: np.ndarray | None = None) -> tuple[np.ndarray, tuple[str, ...]]:
        """Full q from named joint values, and the names the model does not have."""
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

    def placements(self, q: np.ndarray) -> np.ndarray:
        """(G, 7) world placement [wxyz, xyz] of every visual geometry."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.visual, self.vdata)
        return np.array([pose7(p) for p in self.vdata.oMg]).reshape(-1, 7)

    def link_positions(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World position of every frame (link) by name."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return {f.name: self.data.oMf[i].translation.copy() for i, f in enumerate(self.model.frames)}

    def extent(self) -> tuple[float, float]:
        """(ground z, height) of the robot at the neutral posture: lowest and highest frame."""
        z = np.array([p[2] for p in self.link_positions(self.q0).values()])
        return float(z.min()), float(z.max() - z.min())
