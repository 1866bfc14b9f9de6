"""Ground truth for tests and the console: contact forces on the robot and object poses.

MuJoCo contact ``i`` has a frame whose first row is the normal pointing from geom1 to geom2;
``mj_contactForce`` gives the force in that frame, and ``frame.T @ f`` in the world frame is the
force geom1 exerts on geom2 (geom2 exerts the opposite on geom1). Contacts are summed per
(robot body, other body) pair; the reported position is the force-weighted mean contact point.
A self-contact (two robot links) is reported once, on the second link.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .model import SimModel


@dataclass(frozen=True)
class BodyContact:
    """Summed contact between a robot body and another body (world frame, N and m)."""

    body: str
    other: str
    force: tuple[float, float, float]
    position: tuple[float, float, float]


@dataclass(frozen=True)
class BodyPose:
    name: str
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]


def robot_contacts(sim: SimModel, data: mujoco.MjData, limit: int = 256) -> list[BodyContact]:
    """Contact forces acting on robot bodies, summed per body pair (at most ``limit``)."""
    model = sim.model
    sums: dict[tuple[int, int], list[np.ndarray]] = {}
    f6 = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        b1 = int(model.geom_bodyid[c.geom1])
        b2 = int(model.geom_bodyid[c.geom2])
        r1, r2 = b1 in sim.robot_bodies, b2 in sim.robot_bodies
        if not (r1 or r2):
            continue
        mujoco.mj_contactForce(model, data, i, f6)
        on_geom2 = c.frame.reshape(3, 3).T @ f6[:3]
        if r2:
            key, force = (b2, b1), on_geom2
        else:
            key, force = (b1, b2), -on_geom2
        acc = sums.setdefault(key, [np.zeros(3), np.zeros(3), np.zeros(1), np.zeros(3), np.zeros(1)])
        w = float(np.linalg.norm(force))
        acc[0] += force
        acc[1] += w * c.pos
        acc[2] += w
        acc[3] += c.pos
        acc[4] += 1
    out = []
    for (body, other), (force, wpos, wsum, pos, count) in sums.items():
        position = wpos / wsum[0] if wsum[0] > 1e-12 else pos / count[0]
        out.append(BodyContact(model.body(body).name, model.body(other).name or "world",
                               tuple(float(x) for x in force), tuple(float(x) for x in position)))
        if len(out) >= limit:
            break
    return out


def object_poses(sim: SimModel, data: mujoco.MjData) -> list[BodyPose]:
    """World pose of every scene object (quaternion w, x, y, z)."""
    out = []
    for name in sim.objects:
        bid = sim.model.body(name).id
        out.append(BodyPose(name, tuple(float(x) for x in data.xpos[bid]), tuple(float(x) for x in data.xquat[bid])))
    return out


SOLES = ("leg_left_6_link", "leg_right_6_link")
"""Talos' sole links (the floating base's feet)."""

GROUND_TOLERANCE = 0.005
"""m: a sole vertex this close to the floor counts as on it (the contact penetrates about 1 mm)."""


def ground_points(sim: SimModel, data: mujoco.MjData, bodies: tuple[str, ...] = SOLES,
                  tolerance: float = GROUND_TOLERANCE) -> np.ndarray:
    """World points (N x 3) of the bodies' collision meshes within ``tolerance`` of the floor: the
    ground truth of the soles' footprint, whose convex hull is the support polygon. (MuJoCo's own
    contact points, 3 per sole, jump around a rocking sole and often lie on one edge, so their hull
    is not the support polygon.) Needs the positions of ``data`` current (``mj_forward``)."""
    m = sim.model
    floor = float(m.geom("floor").pos[2])
    out = []
    for name in bodies:
        b = m.body(name).id
        for g in range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b]):
            mesh = int(m.geom_dataid[g])
            if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH or mesh < 0:
                continue
            verts = m.mesh_vert[m.mesh_vertadr[mesh]:m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
            world = data.geom_xpos[g] + verts @ data.geom_xmat[g].reshape(3, 3).T
            out.append(world[world[:, 2] < floor + tolerance])
    return np.vstack(out) if out else np.zeros((0, 3))
