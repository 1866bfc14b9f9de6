"""Self-collision distances and their gradients (paper Eqs. 9-16), with coal on convex geometry.

Broad phase (temporal): every pair keeps a lower bound of its distance; after an exact check it is
the distance, and each step lowers it by a bound on how much the step can change it:
Σ|Δq_i|·R_i(g) over the joints moving exactly one of the two geometries (R_i(g) a posture-free
reach of joint i: one matrix-vector product for all pairs). Only pairs whose bound is under the
activation distance go to coal (GJK on convex hulls
or capsules, through Pinocchio's ``computeDistance``). For those,
Eq. 10 gives the distance gradient from the nearest points and the point Jacobians:

    ∂d/∂q = (1/d) [J_a^T (p_a - p_b) + J_b^T (p_b - p_a)]^T = n^T (J_b(p_b) - J_a(p_a)),

with n = (p_b - p_a)/d (coal's normal, which stays valid when hulls interpenetrate, d < 0).
Point Jacobians come from the world-frame joint Jacobians: for a point p on joint k's body,
n^T J_p = n^T J_lin,k + (p × n)^T J_ang,k, columns restricted to joint k's support.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from kagami.robot.model import RobotModel


@dataclass(frozen=True, eq=False)
class PairDistance:
    """One checked pair: index into the model's pairs, signed distance, nearest points, normal a->b."""

    pair: int
    distance: float
    p_a: np.ndarray
    p_b: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True, eq=False)
class NearPairs:
    """The checked pairs of one step as arrays (k pairs): indices, distances, points, normals."""

    pairs: np.ndarray
    distance: np.ndarray
    p_a: np.ndarray
    p_b: np.ndarray
    normal: np.ndarray

    def __len__(self) -> int:
        return len(self.pairs)

    def item(self, i: int) -> PairDistance:
        return PairDistance(int(self.pairs[i]), float(self.distance[i]), self.p_a[i], self.p_b[i], self.normal[i])

    def nearest(self) -> PairDistance | None:
        return self.item(int(np.argmin(self.distance))) if len(self) else None


EMPTY = NearPairs(np.zeros(0, dtype=int), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))


def _geometry_points(obj: pin.GeometryObject) -> np.ndarray:
    geo = obj.geometry
    if isinstance(geo, coal.ConvexBase):
        return np.asarray(geo.points(), dtype=float).reshape(-1, 3)
    if isinstance(geo, coal.Capsule):
        r, h = geo.radius, geo.halfLength
        return np.array([[0, 0, -h - r], [0, 0, h + r], [r, 0, 0], [-r, 0, 0], [0, r, 0], [0, -r, 0]], dtype=float)
    geo.computeLocalAABB()
    box = geo.aabb_local
    lo, hi = np.asarray(box.min_), np.asarray(box.max_)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def bounding_sphere(obj: pin.GeometryObject) -> tuple[np.ndarray, float]:
    """Centre (in the parent joint's frame) and radius of a sphere containing the geometry."""
    pts = _geometry_points(obj)
    if isinstance(obj.geometry, coal.Capsule):
        centre_g, radius = np.zeros(3), obj.geometry.radius + obj.geometry.halfLength
    else:
        centre_g = 0.5 * (pts.max(axis=0) + pts.min(axis=0))
        radius = float(np.linalg.norm(pts - centre_g, axis=1).max())
    return np.asarray(obj.placement.act(centre_g), dtype=float), radius


class SelfCollision:
    """Distances and Eq. 10 gradients of a robot model's self-collision pairs (not thread-safe)."""

    def __init__(self, robot: RobotModel, columns: np.ndarray) -> None:
        """``columns``: the v indices (IK joints) gradients are returned for."""
        self.robot = robot
        self.model = robot.model
        self.geom = robot.collision_model
        self.gdata = self.geom.createData()
        for i in range(len(self.geom.collisionPairs)):
            req = self.gdata.distanceRequests[i]
            req.enable_signed_distance = True
            # Nesterov-accelerated GJK: measured -45 % on one set of pairs, no change on another; same
            # distances to 1 µm
            req.gjk_variant = coal.GJKVariant.NesterovAcceleration
        self.columns = np.asarray(columns, dtype=int)
        objs = self.geom.geometryObjects
        spheres = [bounding_sphere(o) for o in objs]
        self.centres = np.array([c for c, _ in spheres])
        self.radii = np.array([r for _, r in spheres])
        self.joint_of = np.array([o.parentJoint for o in objs], dtype=int)
        self.pair_a = np.array([p.first for p in self.geom.collisionPairs], dtype=int)
        self.pair_b = np.array([p.second for p in self.geom.collisionPairs], dtype=int)
        nv = self.model.nv
        self.support = np.zeros((self.model.njoints, nv), dtype=bool)
        for j in range(1, self.model.njoints):
            for k in self.model.supports[j].tolist()[1:]:
                jm = self.model.joints[k]
                self.support[j, jm.idx_v:jm.idx_v + jm.nv] = True
        self.support_cols = self.support[:, self.columns]
        self.names = [(p.link_a, p.link_b) for p in robot.pairs]
        self.geometry_reach = self._geometry_reach()
        self.reach = self.geometry_reach.max(axis=0)
        sa, sb = self.support[self.joint_of[self.pair_a]], self.support[self.joint_of[self.pair_b]]
        self.motion = (sa & ~sb) * self.geometry_reach[self.pair_a] + (sb & ~sa) * self.geometry_reach[self.pair_b]

    def _geometry_reach(self) -> np.ndarray:
        """R[g, i]: an upper bound on the distance from joint i's axis to any point of geometry g,
        whatever the posture; 0 when joint i does not move g. The distance to a line is 1-Lipschitz,
        so walking up the chain from g: R_i(g) = dist(o_c, axis_i) + |o_c → g| with o_c the next
        joint origin toward g (or g's bounding-sphere centre), whose offset from joint i is fixed in
        joint i's frame; |o_c → g| is the chain of joint offsets plus the bounding sphere. A
        prismatic joint moves every point of g at its own speed: R = 1."""
        m = self.model
        reach = np.zeros((len(self.joint_of), m.nv))
        for g, j in enumerate(self.joint_of):
            k = int(j)
            offset = self.centres[g]  # in joint k's frame: the point the chain below k hangs from
            below = float(self.radii[g])  # |that point -> farthest point of g|
            while k > 0:
                jm = m.joints[k]
                reach[g, jm.idx_v:jm.idx_v + jm.nv] = _joint_reach(jm, offset, below)
                below += float(np.linalg.norm(offset))
                offset = np.asarray(m.jointPlacements[k].translation, dtype=float)
                k = int(m.parents[k])
        return reach

    def motion_bound(self, dq: np.ndarray) -> np.ndarray:
        """Per pair, a bound on how much its distance can change when q moves by dq (straight line):
        Σ |dq_i| R_i(g) over the joints i that move exactly one of its two geometries g."""
        return self.motion @ np.abs(dq)

    @property
    def n_pairs(self) -> int:
        return len(self.pair_a)

    def distances(self, data: pin.Data, candidates: np.ndarray, within: float = np.inf) -> NearPairs:
        """Exact (coal) distances of the ``candidates`` pairs that are < ``within`` (data: after FK)."""
        return self.scan(data, candidates, within)[1]

    def scan(self, data: pin.Data, candidates: np.ndarray, within: float = np.inf) -> tuple[np.ndarray, NearPairs]:
        """Exact (coal) distance of every candidate pair (data: after FK), and the nearest points and
        normals of those < ``within`` (only they are read back from coal: the others' distances
        are all a lower bound needs)."""
        if self.n_pairs == 0 or len(candidates) == 0:
            return np.zeros(0), EMPTY
        pin.updateGeometryPlacements(self.model, data, self.geom, self.gdata)
        compute, geom, gdata = pin.computeDistance, self.geom, self.gdata
        dist, ks, ds, pts = [], [], [], []
        for k in candidates.tolist():
            res = compute(geom, gdata, k)
            d = res.min_distance
            dist.append(d)
            if d < within:
                ks.append(k)
                ds.append(d)
                pts += (res.getNearestPoint1(), res.getNearestPoint2(), res.normal)
        if not ks:
            return np.array(dist), EMPTY
        p = np.array(pts).reshape(-1, 3, 3)
        return np.array(dist), NearPairs(np.array(ks), np.array(ds), p[:, 0], p[:, 1], p[:, 2])

    def gradients(self, data: pin.Data, near: NearPairs) -> np.ndarray:
        """∂d/∂q (Eq. 10) of every near pair, k x len(columns); needs ``computeJointJacobians`` first."""
        k = len(near)
        if not k:
            return np.zeros((0, len(self.columns)))
        n2 = np.concatenate([near.normal, near.normal])
        joints = np.concatenate([self.joint_of[self.pair_a[near.pairs]], self.joint_of[self.pair_b[near.pairs]]])
        # [n^T, (p x n)^T] [J_lin; J_ang] for both points of every pair in one product
        lever = np.concatenate([n2, _cross(np.concatenate([near.p_a, near.p_b]), n2)], axis=1)
        rows = (lever @ data.J[:, self.columns]) * self.support_cols[joints]
        return rows[k:] - rows[:k]


def _joint_reach(jm: pin.JointModel, point: np.ndarray, below: float) -> float:
    """Speed bound of any point of a geometry per unit speed of joint ``jm``: 1 for a prismatic joint;
    otherwise the distance from the joint's axis (through its origin, in its frame; the origin itself
    for a joint of another type) to ``point``, plus ``below``, how far the geometry reaches from it."""
    name = jm.shortname()
    if name.startswith("JointModelP"):
        return 1.0
    axis = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}.get(name)
    if axis is None and name == "JointModelRevoluteUnaligned":
        axis = tuple(np.asarray(jm.extract().axis, dtype=float))
    if axis is None:
        return float(np.linalg.norm(point)) + below
    a = np.asarray(axis) / np.linalg.norm(axis)
    return float(np.linalg.norm(point - (point @ a) * a)) + below


def _levi_civita() -> np.ndarray:
    e = np.zeros((3, 3, 3))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        e[i, j, k], e[i, k, j] = 1.0, -1.0
    return np.ascontiguousarray(e.reshape(3, 9).T)


_EPS_T = _levi_civita()
"""ε_ijk as a 9 x 3 matrix: (a_j b_k) @ it = a x b."""


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of k x 3 arrays in two numpy calls (np.cross is slow for small arrays)."""
    return (a[:, :, None] * b[:, None, :]).reshape(-1, 9) @ _EPS_T


def all_distances(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Exact signed distance of every pair at q (slow: for tests and offline metrics)."""
    data, gdata = robot.model.createData(), robot.collision_model.createData()
    for req in gdata.distanceRequests:
        req.enable_signed_distance = True
    pin.updateGeometryPlacements(robot.model, data, robot.collision_model, gdata, q)
    pin.computeDistances(robot.collision_model, gdata)
    return np.array([r.min_distance for r in gdata.distanceResults])
