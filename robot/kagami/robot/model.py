"""The reduced robot model of a profile: Pinocchio kinematics plus convex self-collision geometry.

:func:`build_model` loads the profile's URDF from example-robot-data, locks every joint that is
not active (legs at their standing posture, base fixed), replaces collision meshes by convex hulls
(or fitted capsules, :mod:`kagami.robot.geometry`), and keeps only the self-collision pairs that can
change (paper Eqs. 9-16): the pairs :mod:`kagami.robot.pairs` keeps, minus pairs already within the
safety margin at the reference posture (the over-approximating hulls touch there, as MoveIt's
"default" pairs). Retargeting, servo and console use this model instead of loading URDFs themselves.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from .geometry import pin_to_coal, to_capsule, to_hull
from .pairs import Link, PairRule, select_pairs
from .profile import ProfileError, RobotProfile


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


def _links(model: pin.Model, geom: pin.GeometryModel) -> list[Link]:
    """Each geometry as the pair rule sees it: its link, the joint moving it and that joint's parent."""
    return [Link(model.frames[o.parentFrame].name, int(o.parentJoint), int(model.parents[o.parentJoint]))
            for o in geom.geometryObjects]


def _select_pairs(model: pin.Model, geom: pin.GeometryModel, profile: RobotProfile,
                  q_ref: np.ndarray) -> tuple[list[CollisionPair], dict[str, int]]:
    """The pair rule's pairs, minus those within the safety margin at ``q_ref`` (coal distances)."""
    links = _links(model, geom)
    candidates, dropped = select_pairs(links, PairRule.of(profile))
    data, gdata = model.createData(), geom.createData()
    pin.updateGeometryPlacements(model, data, geom, gdata, q_ref)
    objs = geom.geometryObjects
    dropped["touching_at_reference"] = 0
    pairs = []
    for i, j in candidates:
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        d = coal.distance(objs[i].geometry, pin_to_coal(gdata.oMg[i]), objs[j].geometry, pin_to_coal(gdata.oMg[j]),
                          req, res)
        if d <= profile.collision.safety_margin:
            dropped["touching_at_reference"] += 1
            continue
        pairs.append(CollisionPair(i, j, links[i].name, links[j].name))
    return pairs, dropped


def _reduce(profile: RobotProfile) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    """The URDF's model and geometry with every joint but the active ones locked at the profile's values."""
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
    active = set(profile.active_joints)
    lock = [jid for jid in range(1, full.njoints) if full.names[jid] not in active]
    model, (gcol, gvis) = pin.buildReducedModel(full, [gcol, gvis], lock, _full_configuration(full, profile))
    if {model.names[jid] for jid in range(1, model.njoints)} != active:
        raise ProfileError(f"{profile.name}: reduced model joints differ from joints.active")
    return model, gcol, gvis


def _reference(model: pin.Model, profile: RobotProfile) -> np.ndarray:
    q_ref = pin.neutral(model)
    for name, value in profile.reference_posture.items():
        q_ref[model.joints[model.getJointId(name)].idx_q] = value
    return np.clip(q_ref, model.lowerPositionLimit, model.upperPositionLimit)


def build_model(profile: RobotProfile) -> RobotModel:
    """Load and reduce the profile's robot (see module doc); raises ProfileError on mismatches."""
    if profile.base != "fixed":
        raise ProfileError(f"{profile.name}: base {profile.base!r} is not supported yet (only 'fixed')")
    model, gcol, gvis = _reduce(profile)
    q_ref = _reference(model, profile)
    convert = to_capsule if profile.collision.geometry == "capsule" else to_hull
    for obj in gcol.geometryObjects:
        convert(obj)
    pairs, dropped = _select_pairs(model, gcol, profile, q_ref) if profile.collision.enabled else ([], {})
    for p in pairs:
        gcol.addCollisionPair(pin.CollisionPair(p.geom_a, p.geom_b))
    return RobotModel(profile=profile, model=model, collision_model=gcol, visual_model=gvis, q_reference=q_ref,
                      pairs=tuple(pairs), dropped_pairs=dropped)
