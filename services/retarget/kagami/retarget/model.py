"""The reduced robot model of a profile: Pinocchio kinematics plus convex self-collision geometry.

:func:`build_model` loads the profile's URDF from example-robot-data, locks every joint that is
not active (legs at their standing posture, base fixed), replaces collision meshes by convex hulls
(or fitted capsules), and keeps only the self-collision pairs that can change (paper Eqs. 9-16):
all geometry pairs minus pairs on one rigid body, adjacent bodies, SRDF-disabled pairs, the
profile's ``disabled_pairs``, and pairs already within the safety margin at the reference posture
(the over-approximating hulls touch there, as MoveIt's "default" pairs). Sim, servo and console
reuse this model instead of loading URDFs themselves.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from .profile import ProfileError, RobotProfile, srdf_disabled_pairs


@dataclass(frozen=True, eq=False)
class CollisionPair:
    """One self-collision pair: geometry indices and the links (frames) they belong to."""

    geom_a: int
    geom_b: int
    link_a: str
    link_b: str


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A profile's reduced model (see module doc). Arrays are indexed in the reduced model's q."""

    profile: RobotProfile
    model: pin.Model
    collision_model: pin.GeometryModel
    visual_model: pin.GeometryModel
    q_reference: np.ndarray
    pairs: tuple[CollisionPair, ...]
    dropped_pairs: dict[str, int] = field(default_factory=dict)
    """Why candidate pairs were removed: reason -> count."""

    def idx_q(self, joint: str) -> int:
        jid = self.model.getJointId(joint)
        if jid >= self.model.njoints:
            raise KeyError(f"joint {joint!r} is not in the reduced model of {self.profile.name}")
        return int(self.model.joints[jid].idx_q)

    def indices(self, joints: tuple[str, ...]) -> np.ndarray:
        """q indices (== v indices: 1-DoF joints, fixed base) of ``joints``."""
        return np.array([self.idx_q(j) for j in joints], dtype=int)

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.model.lowerPositionLimit, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.model.upperPositionLimit, dtype=float)

    def frame_id(self, frame: str) -> int:
        fid = self.model.getFrameId(frame)
        if fid >= self.model.nframes:
            raise KeyError(f"frame {frame!r} is not in the model of {self.profile.name}")
        return int(fid)


def _full_configuration(model: pin.Model, profile: RobotProfile) -> np.ndarray:
    q = pin.neutral(model)
    for name, value in {**profile.locked_joints, **profile.reference_posture}.items():
        jid = model.getJointId(name)
        q[model.joints[jid].idx_q] = value
    return q


def _to_hull(obj: pin.GeometryObject) -> None:
    geo = obj.geometry
    if isinstance(geo, coal.BVHModelBase):
        geo.buildConvexHull(True, "Qt")
        obj.geometry = geo.convex


def _vertices(geo: coal.CollisionGeometry) -> np.ndarray | None:
    if isinstance(geo, coal.BVHModelBase):
        return np.asarray(geo.vertices(), dtype=float).reshape(-1, 3)
    if isinstance(geo, coal.ConvexBase):
        return np.asarray(geo.points(), dtype=float).reshape(-1, 3)
    return None


def fit_capsule(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A capsule containing ``points`` (N x 3): centre, unit axis, radius, half length.

    Axis = principal direction of the points; radius = largest distance to the axis; half length
    chosen so the end caps contain the extreme points.
    """
    centre = 0.5 * (points.max(axis=0) + points.min(axis=0))
    _, _, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    axis = vt[0] / np.linalg.norm(vt[0])
    rel = points - centre
    t = rel @ axis
    perp = np.linalg.norm(rel - np.outer(t, axis), axis=1)
    radius = float(perp.max())
    # each point needs |t| <= half + sqrt(r^2 - perp^2)
    half = float(np.max(np.abs(t) - np.sqrt(np.maximum(radius**2 - perp**2, 0.0))))
    return centre, axis, radius, max(half, 0.0)


def _to_capsule(obj: pin.GeometryObject) -> None:
    pts = _vertices(obj.geometry)
    if pts is None or len(pts) < 4:
        return
    pts = pts * np.asarray(obj.meshScale, dtype=float)
    centre, axis, radius, half = fit_capsule(pts)
    z = np.array([0.0, 0.0, 1.0])
    rot = pin.Quaternion.FromTwoVectors(z, axis).matrix()
    obj.geometry = coal.Capsule(radius, 2.0 * half)
    obj.placement = obj.placement * pin.SE3(rot, centre)
    obj.meshScale = np.ones(3)


def _link_allowed(name: str, patterns: tuple[str, ...]) -> bool:
    return not patterns or any(fnmatch.fnmatchcase(name, p) for p in patterns)


def _select_pairs(model: pin.Model, geom: pin.GeometryModel, profile: RobotProfile,
                  q_ref: np.ndarray) -> tuple[list[CollisionPair], dict[str, int]]:
    col = profile.collision
    links = [model.frames[o.parentFrame].name for o in geom.geometryObjects]
    srdf = srdf_disabled_pairs(profile.srdf_path) if col.use_srdf else set()
    disabled = [(a, b) for a, b in col.disabled_pairs]
    data, gdata = model.createData(), geom.createData()
    pin.updateGeometryPlacements(model, data, geom, gdata, q_ref)
    dropped = {"same_body": 0, "adjacent": 0, "srdf": 0, "profile": 0, "link_filter": 0, "touching_at_reference": 0}
    pairs = []
    objs = geom.geometryObjects
    for i in range(len(objs)):
        for j in range(i + 1, len(objs)):
            a, b = objs[i], objs[j]
            ja, jb = a.parentJoint, b.parentJoint
            if ja == jb:
                dropped["same_body"] += 1
                continue
            if model.parents[ja] == jb or model.parents[jb] == ja:
                dropped["adjacent"] += 1
                continue
            la, lb = links[i], links[j]
            if not (_link_allowed(la, col.links) and _link_allowed(lb, col.links)):
                dropped["link_filter"] += 1
                continue
            if frozenset((la, lb)) in srdf:
                dropped["srdf"] += 1
                continue
            if any((fnmatch.fnmatchcase(la, p) and fnmatch.fnmatchcase(lb, q)) or
                   (fnmatch.fnmatchcase(lb, p) and fnmatch.fnmatchcase(la, q)) for p, q in disabled):
                dropped["profile"] += 1
                continue
            req, res = coal.DistanceRequest(), coal.DistanceResult()
            d = coal.distance(a.geometry, pin_to_coal(gdata.oMg[i]), b.geometry, pin_to_coal(gdata.oMg[j]), req, res)
            if d <= col.safety_margin:
                dropped["touching_at_reference"] += 1
                continue
            pairs.append(CollisionPair(i, j, la, lb))
    return pairs, dropped


def pin_to_coal(m: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(m.rotation, m.translation)


def build_model(profile: RobotProfile) -> RobotModel:
    """Load and reduce the profile's robot (see module doc); raises ProfileError on mismatches."""
    if profile.base != "fixed":
        raise ProfileError(f"{profile.name}: base {profile.base!r} is not supported yet (only 'fixed')")
    urdf = str(profile.urdf_path)
    dirs = [str(p) for p in profile.package_dirs]
    full = pin.buildModelFromUrdf(urdf)
    gcol = pin.buildGeomFromUrdf(full, urdf, pin.COLLISION, package_dirs=dirs)
    gvis = pin.buildGeomFromUrdf(full, urdf, pin.VISUAL, package_dirs=dirs)
    missing = [j for j in profile.active_joints if not full.existJointName(j)]
    if missing:
        raise ProfileError(f"{profile.name}: active joints not in the URDF: {', '.join(missing)}")
    for name in profile.active_joints:
        if full.joints[full.getJointId(name)].nq != 1:
            raise ProfileError(f"{profile.name}: active joint {name!r} is not a 1-DoF joint")
    q_full = _full_configuration(full, profile)
    active = set(profile.active_joints)
    lock = [jid for jid in range(1, full.njoints) if full.names[jid] not in active]
    model, (gcol, gvis) = pin.buildReducedModel(full, [gcol, gvis], lock, q_full)
    order = [model.names[jid] for jid in range(1, model.njoints)]
    if set(order) != active:
        raise ProfileError(f"{profile.name}: reduced model joints differ from joints.active")
    q_ref = pin.neutral(model)
    for name, value in profile.reference_posture.items():
        q_ref[model.joints[model.getJointId(name)].idx_q] = value
    q_ref = np.clip(q_ref, model.lowerPositionLimit, model.upperPositionLimit)
    convert = _to_capsule if profile.collision.geometry == "capsule" else _to_hull
    for obj in gcol.geometryObjects:
        convert(obj)
    pairs, dropped = _select_pairs(model, gcol, profile, q_ref) if profile.collision.enabled else ([], {})
    for p in pairs:
        gcol.addCollisionPair(pin.CollisionPair(p.geom_a, p.geom_b))
    return RobotModel(profile=profile, model=model, collision_model=gcol, visual_model=gvis, q_reference=q_ref,
                      pairs=tuple(pairs), dropped_pairs=dropped)
