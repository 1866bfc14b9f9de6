"""The scene of the paper's first experiment (Sec. IX, Fig. 6): a table in front of the robot with
a few graspable objects and a bin, on a floor. Off by default (``--scene``).

Positions are in the world frame, which is the robot base frame (x forward, y left, z up, origin
at the base link); the floor sits just under the robot's lowest point at the locked leg posture.
Scene geoms collide with the robot and with each other (contype 1, conaffinity 3, see
:mod:`kagami.sim.model`). Sizes suit Talos (gripper opening about 8 cm, arm reach about 0.6 m).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

WORLD_CONTYPE = 1
WORLD_CONAFFINITY = 3
TABLE_HEIGHT = 0.80
"""Table top above the floor [m] (the base link of Talos in half-sitting is about 1.06 m up)."""


@dataclass(frozen=True)
class Graspable:
    name: str
    shape: str  # box | cylinder | sphere
    size: tuple[float, ...]
    xy: tuple[float, float]
    mass: float
    rgba: tuple[float, float, float, float]


OBJECTS: tuple[Graspable, ...] = (
    Graspable("cube", "box", (0.025, 0.025, 0.025), (0.40, 0.25), 0.10, (0.9, 0.2, 0.2, 1.0)),
    Graspable("can", "cylinder", (0.03, 0.05), (0.45, 0.0), 0.15, (0.2, 0.6, 0.9, 1.0)),
    Graspable("ball", "sphere", (0.03,), (0.40, -0.15), 0.08, (0.2, 0.8, 0.3, 1.0)),
)
"""Graspable objects: name, geom type, MuJoCo half-sizes, table position (x, y), mass [kg]."""

TABLE_CENTER = (0.45, 0.0)
TABLE_HALF = (0.20, 0.55, 0.02)
BIN_CENTER = (0.42, -0.33)
"""Within the right arm's reach with the gripper held pointing down (the paper's scene has the bin within
reach): its near wall 5 cm from the ball. At (0.42, -0.42) the retarget reached the bin only by pitching
the torso forward by 0.4 rad (its wrist joints 5 and 6 already at their limits holding the orientation), which
needs more than the torso's 78 N·m: saturated, the servo's computed torque oscillated (joints 0.2-0.5 rad
off their steady reference) and shook the ball out (measured, tests/e2e/README.md)."""
BIN_HALF = (0.10, 0.10, 0.06)
BIN_WALL = 0.005


def lowest_point(spec: mujoco.MjSpec, posture: Mapping[str, float] | None = None) -> float:
    """Lowest z of the robot's collision geometry (axis-aligned boxes) at qpos = 0, or with the
    joints named in ``posture`` at those angles (the floating base's legs at their reference)."""
    model = spec.copy().compile()
    data = mujoco.MjData(model)
    for name, value in (posture or {}).items():
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    mujoco.mj_forward(model, data)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    low = np.inf
    for g in range(model.ngeom):
        center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        corners = center + signs * half
        z = data.geom_xpos[g, 2] + corners @ data.geom_xmat[g].reshape(3, 3)[2]
        low = min(low, float(z.min()))
    return low if np.isfinite(low) else 0.0


def sole_height(spec: mujoco.MjSpec, posture: Mapping[str, float]) -> float:
    """Exact lowest z of the robot's collision geometry with the joints in ``posture`` at those angles:
    mesh geoms by their vertices (what MuJoCo collides: their convex hull), other geoms by their
    bounding box. The floating base's floor goes here, so the feet start on it (the bounding boxes of
    :func:`lowest_point` put the floor 38 mm too low under Talos' rotated foot meshes)."""
    model = spec.copy().compile()
    data = mujoco.MjData(model)
    for name, value in posture.items():
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    mujoco.mj_forward(model, data)
    low = np.inf
    for g in range(model.ngeom):
        rot = data.geom_xmat[g].reshape(3, 3)
        mesh = int(model.geom_dataid[g])
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and mesh >= 0:
            start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            points = model.mesh_vert[start:start + count]
        else:
            center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
            points = center + _SIGNS * half
        low = min(low, float((data.geom_xpos[g, 2] + points @ rot[2]).min()))
    return low if np.isfinite(low) else 0.0


_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def _geom(body: mujoco.MjsBody, name: str, gtype: mujoco.mjtGeom, size: tuple[float, ...],
          pos: tuple[float, float, float], rgba: tuple[float, float, float, float]) -> mujoco.MjsGeom:
    g = body.add_geom()
    g.name = name
    g.type = gtype
    g.size = list(size) + [0.0] * (3 - len(size))
    g.pos = list(pos)
    g.rgba = list(rgba)
    g.contype = WORLD_CONTYPE
    g.conaffinity = WORLD_CONAFFINITY
    g.condim = 4 if name.startswith("obj") else 3
    g.friction = [1.0, 0.01, 0.001]
    return g


_SHAPES = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
           "sphere": mujoco.mjtGeom.mjGEOM_SPHERE}


GRASP_IMPRATIO = 10.0
"""Frictional-to-normal impedance ratio with elliptic friction cones (MuJoCo's advice for grasping): with
the default pyramidal cone and ratio 1 the soft contacts let a pinched object creep out of the
gripper (measured: the ball slips 2.4 cm in 1 s and falls within 2 s; with these, 2 mm in 3 s)."""


FLOOR_GAP = 0.002
"""m between the robot's lowest point and the floor (fixed base: never touching; floating: it drops onto it)."""


def add_floor(spec: mujoco.MjSpec, floor_z: float, gap: float = FLOOR_GAP) -> float:
    """A floor plane ``gap`` below ``floor_z``; returns its height."""
    z = floor_z - gap
    _geom(spec.worldbody, "floor", mujoco.mjtGeom.mjGEOM_PLANE, (3.0, 3.0, 0.05), (0.0, 0.0, z), (0.8, 0.8, 0.8, 1.0))
    return z


def add_scene(spec: mujoco.MjSpec, floor_z: float, floor_at: float | None = None) -> tuple[str, ...]:
    """Add floor, table, bin and :data:`OBJECTS` to ``spec``; returns the graspable objects' names.

    The table stands :data:`TABLE_HEIGHT` above ``floor_z - FLOOR_GAP``; the floor plane is there too
    unless ``floor_at`` puts it elsewhere (the floating base: under its soles, so the table keeps the
    height relative to the pelvis that it has on the fixed base).
    Also sets the contact model for grasping: elliptic friction cones, :data:`GRASP_IMPRATIO`.
    """
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = GRASP_IMPRATIO
    world = spec.worldbody
    ground = add_floor(spec, floor_z) if floor_at is None else add_floor(spec, floor_at, gap=0.0)
    top = floor_z - FLOOR_GAP + TABLE_HEIGHT
    table = world.add_body()
    table.name = "table"
    table.pos = [TABLE_CENTER[0], TABLE_CENTER[1], top - TABLE_HALF[2]]
    _geom(table, "table/top", mujoco.mjtGeom.mjGEOM_BOX, TABLE_HALF, (0.0, 0.0, 0.0), (0.6, 0.4, 0.2, 1.0))
    leg_h = (top - ground - 2 * TABLE_HALF[2]) / 2
    for k, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        _geom(table, f"table/leg{k}", mujoco.mjtGeom.mjGEOM_BOX, (0.02, 0.02, leg_h),
              (sx * (TABLE_HALF[0] - 0.03), sy * (TABLE_HALF[1] - 0.03), -TABLE_HALF[2] - leg_h), (0.5, 0.3, 0.2, 1.0))
    bin_body = world.add_body()
    bin_body.name = "bin"
    bin_body.pos = [BIN_CENTER[0], BIN_CENTER[1], top + BIN_HALF[2]]
    hx, hy, hz = BIN_HALF
    w = BIN_WALL
    grey = (0.3, 0.3, 0.35, 1.0)
    _geom(bin_body, "bin/bottom", mujoco.mjtGeom.mjGEOM_BOX, (hx, hy, w), (0.0, 0.0, -hz + w), grey)
    for k, (size, pos) in enumerate((((w, hy, hz), (hx - w, 0.0, 0.0)), ((w, hy, hz), (-hx + w, 0.0, 0.0)),
                                     ((hx, w, hz), (0.0, hy - w, 0.0)), ((hx, w, hz), (0.0, -hy + w, 0.0)))):
        _geom(bin_body, f"bin/wall{k}", mujoco.mjtGeom.mjGEOM_BOX, size, pos, grey)
    names = []
    for obj in OBJECTS:
        body = world.add_body()
        body.name = obj.name
        half_z = obj.size[-1] if obj.shape != "sphere" else obj.size[0]
        body.pos = [obj.xy[0], obj.xy[1], top + half_z + 0.001]
        body.add_freejoint()
        g = _geom(body, f"obj/{obj.name}", _SHAPES[obj.shape], obj.size, (0.0, 0.0, 0.0), obj.rgba)
        g.mass = obj.mass
        names.append(obj.name)
    light = world.add_light()
    light.pos = [0.0, 0.0, 3.0]
    light.dir = [0.0, 0.0, -1.0]
    return tuple(names)
