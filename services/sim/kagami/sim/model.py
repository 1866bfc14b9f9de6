"""The MuJoCo model of a robot profile: the same URDF, joints, hands and self-collision pairs that
retargeting uses, with one position control unit per active joint (paper Fig. 4).

:func:`build_model` is the one entry point (also used by the servo to compare Pinocchio's dynamics
with MuJoCo's ``mj_inverse`` on exactly this model). Building steps:

1. the profile's URDF with ``package://`` mesh paths resolved against its ``package_dirs``, loaded
   by ``MjSpec`` with static bodies kept (every URDF link is a MuJoCo body of the same name) and
   visual meshes discarded (collision geometry only);
2. the base welded to the world at the origin (world frame = robot base frame: x forward, y left,
   z up); locked joints removed and their bodies welded at the locked angle (as Pinocchio's
   reduced model does); joints neither active nor locked are locked at 0;
3. one ``general`` actuator per active joint realising :mod:`kagami.sim.actuator`;
4. collision filtering: the profile's self-collision pairs (the pair rule of :mod:`kagami.robot.pairs`,
   the one retargeting's model applies) collide through MuJoCo's broad phase; every other link pair
   gets an ``exclude``; pairs already within the profile's safety margin at the reference posture are
   excluded too (listed in ``dropped_pairs``), as retargeting drops them;
5. optionally the scene of the paper's first experiment (:mod:`kagami.sim.scene`);
6. finger linkages: for a hand with ``mimic = true`` in the profile, each URDF joint carrying
   ``<mimic joint=driver multiplier offset>`` (``fixed`` in Talos' reduced URDF, so retargeting and
   the servo see rigid fingers) becomes a hinge (URDF axis and limits) coupled to its driver by a
   joint equality, q = offset + multiplier * q_driver, so closing the gripper closes the fingers.
   Finger links collide with the scene; among robot links they keep the rigid model's
   self-collision pairs (their own gripper's links are excluded).

Passive joint properties of the URDF (``<dynamics damping friction>``) belong to the "physical
joint" of Fig. 4 and are kept unless ``passive=False``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np

from kagami.robot import Link, PairRule, RobotProfile, select_pairs

from .actuator import PositionControlUnit, from_params, mujoco_gain_bias
from .scene import add_floor, add_scene, lowest_point, sole_height

ROBOT_CONTYPE = 2
"""Robot geoms: contype bit 2, conaffinity bit 1 (plus bit 2 when self-collision is on: robot links
then collide through the filter, and every link pair that is not checked gets an ``exclude``)."""
ROBOT_CONAFFINITY = 1


@dataclass(frozen=True)
class HandJoints:
    """Indices (into :attr:`SimModel.joints`) and open/closed values of one hand's joints."""

    side: str
    index: tuple[int, ...]
    open: tuple[float, ...]
    closed: tuple[float, ...]

    def at(self, closure: float) -> np.ndarray:
        """Joint targets at ``closure`` in [0, 1] (0 = open, 1 = closed)."""
        c = min(1.0, max(0.0, float(closure)))
        return np.asarray(self.open) + c * (np.asarray(self.closed) - np.asarray(self.open))


@dataclass(frozen=True)
class ImuSensors:
    """Where the IMU's gyro and accelerometer readings lie in ``MjData.sensordata``."""

    link: str
    site: int
    gyro_adr: int
    accel_adr: int


@dataclass(frozen=True)
class SimModel:
    """A compiled MuJoCo model plus the maps between profile joint names and MuJoCo indices."""

    model: mujoco.MjModel
    joints: tuple[str, ...]
    """Actuated joints, in profile order (``active_joints``; hand joints included)."""
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    unit: PositionControlUnit
    hands: Mapping[str, HandJoints]
    reference: np.ndarray
    """Initial posture of :attr:`joints` (the profile's reference posture, 0 elsewhere, within limits)."""
    robot_bodies: frozenset[int]
    """Body ids belonging to the robot (everything but the world and scene bodies)."""
    objects: tuple[str, ...] = ()
    """Names of the scene's free bodies (graspable objects), reported as ObjectPose."""
    self_pairs: tuple[tuple[str, str], ...] = ()
    """Link pairs checked for self-collision."""
    dropped_pairs: tuple[tuple[str, str], ...] = ()
    """Profile self-collision pairs within the safety margin at the reference posture (not simulated)."""
    locked: Mapping[str, float] = field(default_factory=dict)
    base: str = "fixed"
    """``fixed`` or ``floating`` (:data:`BASES`)."""
    imu: ImuSensors | None = None
    """The torso IMU's sensors (floating base only)."""

    def index(self, name: str) -> int:
        """Position of joint ``name`` in :attr:`joints` (KeyError when unknown)."""
        try:
            return self.joints.index(name)
        except ValueError:
            raise KeyError(f"unknown joint {name!r}") from None

    def body_id(self, name: str) -> int:
        """MuJoCo body id of a robot link (KeyError when unknown or not a robot body)."""
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0 or bid not in self.robot_bodies:
            raise KeyError(f"unknown robot body {name!r}")
        return bid

    def initial_data(self) -> mujoco.MjData:
        """MjData at the reference posture, zero velocity, actuators commanding that posture."""
        data = mujoco.MjData(self.model)
        data.qpos[self.qpos_adr] = self.reference
        data.ctrl[self.actuator_ids] = self.reference
        mujoco.mj_forward(self.model, data)
        return data


# ---------------------------------------------------------------- URDF -> MjSpec

def resolve_package_paths(urdf: str, package_dirs: Sequence[Path]) -> str:
    """Replace ``package://pkg/rest`` by the first existing ``<dir>/pkg/rest`` (MuJoCo has no ROS)."""

    def repl(m: re.Match[str]) -> str:
        rel = m.group(1)
        for d in package_dirs:
            candidate = Path(d) / rel
            if candidate.exists():
                return f'filename="{candidate}"'
        raise FileNotFoundError(f"mesh package://{rel} not found under {', '.join(map(str, package_dirs))}")

    return re.sub(r'filename="package://([^"]+)"', repl, urdf)


def _with_compiler(urdf: str) -> str:
    """Insert MuJoCo's URDF extension: keep static bodies, drop visual geoms, keep URDF inertias."""
    start = urdf.index("<robot")
    end = urdf.index(">", start) + 1
    ext = '<mujoco><compiler fusestatic="false" discardvisual="true" balanceinertia="false"/></mujoco>'
    return urdf[:end] + ext + urdf[end:]


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, float), np.asarray(b, float))
    return out


def _lock_joint(spec: mujoco.MjSpec, name: str, value: float) -> None:
    """Remove a hinge/slide joint, welding its body to the parent at ``value``."""
    joint = spec.joint(name)
    if joint is None:
        raise KeyError(f"locked joint {name!r} is not in the model")
    body = joint.parent
    axis = np.asarray(joint.axis, float)
    axis = axis / np.linalg.norm(axis)
    jpos = np.asarray(joint.pos, float)
    rot = np.zeros(9)
    if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        dq = np.zeros(4)
        mujoco.mju_axisAngle2Quat(dq, axis, value)
        mujoco.mju_quat2Mat(rot, dq)
        rb = np.zeros(9)
        mujoco.mju_quat2Mat(rb, np.asarray(body.quat, float))
        # rotation about the joint axis through jpos (body frame): p' = p + R_b (jpos - R(dq) jpos)
        body.pos = np.asarray(body.pos, float) + rb.reshape(3, 3) @ (jpos - rot.reshape(3, 3) @ jpos)
        body.quat = _quat_mul(body.quat, dq)
    elif joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
        rb = np.zeros(9)
        mujoco.mju_quat2Mat(rb, np.asarray(body.quat, float))
        body.pos = np.asarray(body.pos, float) + rb.reshape(3, 3) @ (axis * value)
    else:
        raise ValueError(f"cannot lock joint {name!r} of type {joint.type}")
    spec.delete(joint)


MUJOCO_MESH_FORMATS = (".stl", ".obj", ".msh")


def _convert_meshes(spec: mujoco.MjSpec) -> None:
    """Meshes MuJoCo cannot decode (e.g. COLLADA ``.dae``) are read with coal's loader (assimp) and
    given to MuJoCo as vertices and faces (MuJoCo collides with their convex hull either way)."""
    for mesh in spec.meshes:
        if not mesh.file or Path(mesh.file).suffix.lower() in MUJOCO_MESH_FORMATS:
            continue
        import coal  # installed with Pinocchio (retarget); only needed for such meshes

        bvh = coal.MeshLoader().load(mesh.file, np.ones(3))
        verts = np.array(bvh.vertices(), dtype=float).reshape(-1, 3)
        faces = np.array([[t[0], t[1], t[2]] for t in (bvh.tri_indices(i) for i in range(bvh.num_tris))], dtype=int)
        if len(verts) < 4:
            raise ValueError(f"mesh {mesh.file} has fewer than 4 vertices")
        mesh.file = ""
        mesh.uservert = verts.ravel()
        mesh.userface = faces.ravel()


INERTIA_FLOOR = 1e-8
"""kg m^2 added to the diagonal of a URDF inertia whose smallest eigenvalue is below it (point masses, which
Pinocchio accepts and MuJoCo rejects); far below any effect on the dynamics."""


def _fix_degenerate_inertias(spec: mujoco.MjSpec) -> list[str]:
    fixed = []
    for body in spec.bodies:
        fi = np.asarray(body.fullinertia, dtype=float)
        if np.isnan(fi[0]):
            diag = np.asarray(body.inertia, dtype=float)
            if body.mass > 0 and diag.min() < INERTIA_FLOOR:
                body.inertia = np.maximum(diag, INERTIA_FLOOR)
                fixed.append(body.name)
            continue
        full = np.array([[fi[0], fi[3], fi[4]], [fi[3], fi[1], fi[5]], [fi[4], fi[5], fi[2]]])
        if np.linalg.eigvalsh(full).min() < INERTIA_FLOOR:
            body.fullinertia = fi + np.array([INERTIA_FLOOR] * 3 + [0.0] * 3)
            fixed.append(body.name)
    return fixed


BASES = ("fixed", "floating")
"""``fixed``: the base welded to the world, locked joints welded; ``floating``: a free joint on the
base, the profile's locked joints (Talos' legs) driven by position control units like the others."""


def sim_joints(profile: RobotProfile, base: str = "fixed") -> tuple[str, ...]:
    """The joints with a unit: the profile's active joints, then (floating base) its locked ones."""
    if base not in BASES:
        raise ValueError(f"base must be one of {', '.join(BASES)}, got {base!r}")
    return tuple(profile.active_joints) + (tuple(profile.locked_joints) if base == "floating" else ())


def robot_spec(profile: RobotProfile, base: str = "fixed") -> mujoco.MjSpec:
    """MjSpec of the profile's URDF with locked joints welded (no actuators, no collision setup);
    ``base="floating"``: a free joint on the base link and the locked joints kept as hinges."""
    urdf = Path(profile.urdf_path).read_text()
    spec = mujoco.MjSpec.from_string(_with_compiler(resolve_package_paths(urdf, profile.package_dirs)))
    if profile.base != "fixed":
        raise ValueError("the sim supports fixed-base profiles only (upper body)")
    _convert_meshes(spec)
    _fix_degenerate_inertias(spec)
    active = set(sim_joints(profile, base))
    locked = {} if base == "floating" else dict(profile.locked_joints)
    for joint in list(spec.joints):
        if joint.name not in active and joint.name not in locked:
            locked[joint.name] = 0.0
    for name, value in locked.items():
        _lock_joint(spec, name, value)
    _add_mimic_joints(spec, profile)
    if base == "floating":
        root = spec.body(profile.base_frame)
        if root is None or root.parent.name != "world":
            raise ValueError(f"floating base: {profile.base_frame!r} is not the URDF's root link")
        root.add_freejoint().name = FREE_JOINT
    return spec


FREE_JOINT = "base_free"
"""Name of the floating base's free joint (qpos: position, then quaternion w, x, y, z)."""


MIMIC_ARMATURE = 1e-5
"""kg m^2 on each finger hinge: regularises the light finger links (tens of grams) under the coupling."""


def _add_mimic_joints(spec: mujoco.MjSpec, profile: RobotProfile) -> None:
    """A hinge per mimic joint (:attr:`RobotProfile.mimic_joints`) on its child body, held at
    offset + multiplier * q_driver (equality)."""
    for m in profile.mimic_joints:
        body = spec.body(m.child)
        if body is None:
            raise KeyError(f"mimic joint {m.name!r}: link {m.child!r} is not in the model")
        if spec.joint(m.name) is not None:
            raise ValueError(f"mimic joint {m.name!r} already moves in the URDF")
        if spec.joint(m.driver) is None:
            raise KeyError(f"mimic joint {m.name!r}: driver {m.driver!r} is not an active joint")
        joint = body.add_joint()
        joint.name = m.name
        joint.type = mujoco.mjtJoint.mjJNT_HINGE
        joint.axis = list(m.axis)
        joint.pos = [0.0, 0.0, 0.0]
        joint.armature = MIMIC_ARMATURE
        if m.lower is not None and m.upper is not None:
            joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            joint.range = [m.lower, m.upper]
        eq = spec.add_equality()
        eq.name = f"mimic/{m.name}"
        eq.type = mujoco.mjtEq.mjEQ_JOINT
        eq.objtype = mujoco.mjtObj.mjOBJ_JOINT
        eq.name1 = m.name
        eq.name2 = m.driver
        eq.data = np.array([m.offset, m.multiplier] + [0.0] * 10)


# ---------------------------------------------------------------- collision pairs

def _body_names_with_geoms(spec: mujoco.MjSpec) -> list[str]:
    return [b.name for b in spec.bodies if b.name != "world" and len(b.geoms) > 0]


def _rigid_group(model: mujoco.MjModel, rigid_joints: Iterable[str] = ()) -> np.ndarray:
    """For each body, the id of the nearest ancestor (or itself) that has a joint: bodies with the
    same group never move relative to each other. Joints in ``rigid_joints`` (the sim-only finger
    joints) count as rigid, so the pairs are those of the profile's kinematic model."""
    rigid = {model.joint(n).id for n in rigid_joints}
    moving = np.zeros(model.nbody, dtype=int)
    for j in range(model.njnt):
        if j not in rigid:
            moving[model.jnt_bodyid[j]] += 1
    group = np.zeros(model.nbody, dtype=int)
    for b in range(model.nbody):
        a = b
        while a != 0 and moving[a] == 0:
            a = model.body_parentid[a]
        group[b] = a
    return group


def self_collision_pairs(profile: RobotProfile, model: mujoco.MjModel, bodies: Sequence[str]) -> list[tuple[str, str]]:
    """Link pairs to check: :mod:`kagami.robot.pairs`' rule over the links with geometry, each link's
    rigid body its nearest moving ancestor (the sim-only finger joints count as rigid)."""
    if not profile.collision.enabled:
        return []
    group = _rigid_group(model, (m.name for m in profile.mimic_joints))
    links = []
    for name in bodies:
        body = group[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)]
        links.append(Link(name, int(body), int(group[model.body_parentid[body]])))
    kept, _ = select_pairs(links, PairRule.of(profile))
    return [(bodies[i], bodies[j]) for i, j in kept]


def _name_geoms(spec: mujoco.MjSpec) -> dict[str, list[str]]:
    """Give every robot geom a name ``<link>/<k>``; returns link -> geom names."""
    out: dict[str, list[str]] = {}
    for body in spec.bodies:
        if body.name == "world":
            continue
        for k, geom in enumerate(body.geoms):
            if not geom.name:
                geom.name = f"{body.name}/{k}"
            geom.contype = ROBOT_CONTYPE
            geom.conaffinity = ROBOT_CONAFFINITY
            out.setdefault(body.name, []).append(geom.name)
    return out


def _near_pairs(model: mujoco.MjModel, data: mujoco.MjData, pairs: Sequence[tuple[str, str]],
                link_geoms: Mapping[str, list[str]], margin: float) -> list[tuple[str, str]]:
    """Pairs whose geometry is within ``margin`` (signed distance, convex hulls) in ``data``."""
    near = []
    for a, b in pairs:
        for ga in link_geoms.get(a, []):
            ia = model.geom(ga).id
            if any(mujoco.mj_geomDistance(model, data, ia, model.geom(gb).id, margin + 0.05, None) <= margin
                   for gb in link_geoms.get(b, [])):
                near.append((a, b))
                break
    return near


# ---------------------------------------------------------------- the builder

def _limits(model: mujoco.MjModel, joint_ids: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([model.jnt_range[j, 0] if model.jnt_limited[j] else -np.inf for j in joint_ids])
    hi = np.array([model.jnt_range[j, 1] if model.jnt_limited[j] else np.inf for j in joint_ids])
    return lo, hi


def _add_units(spec: mujoco.MjSpec, joints: Sequence[str], unit: PositionControlUnit) -> None:
    """One affine ``general`` actuator per joint realising the position control unit."""
    for i, name in enumerate(joints):
        joint = spec.joint(name)
        if joint is None:
            raise KeyError(f"active joint {name!r} is not in the model")
        gain, bias = mujoco_gain_bias(float(unit.kp[i]), float(unit.kv[i]))
        act = spec.add_actuator()
        act.name = name
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm = [gain] + [0.0] * 9
        act.biasprm = list(bias) + [0.0] * 7
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-float(unit.tau_max[i]), float(unit.tau_max[i])]
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE  # the unit's limit is the torque limit


def _enable_self_collision(spec: mujoco.MjSpec, link_geoms: Mapping[str, list[str]], links: Sequence[str],
                           pairs: Sequence[tuple[str, str]]) -> None:
    """Robot links collide through the filter; every link pair not in ``pairs`` gets an exclude."""
    if not pairs:
        return
    allowed = {frozenset(p) for p in pairs}
    for names in link_geoms.values():
        for name in names:
            spec.geom(name).conaffinity = ROBOT_CONAFFINITY | ROBOT_CONTYPE
    for i, a in enumerate(links):
        for b in links[i + 1:]:
            if frozenset((a, b)) not in allowed:
                spec.add_exclude(bodyname1=a, bodyname2=b)


IMU_SITE = "imu"
IMU_LINK = "torso_2_link"
"""Default link of the floating base's IMU (Talos' torso, paper Fig. 5: "a gyro on the torso")."""


def _add_imu(spec: mujoco.MjSpec, link: str) -> None:
    """A site at the link's origin with a gyro and an accelerometer (MuJoCo's noiseless sensors)."""
    body = spec.body(link)
    if body is None:
        raise KeyError(f"IMU link {link!r} is not in the model")
    site = body.add_site()
    site.name = IMU_SITE
    for name, kind in (("imu/gyro", mujoco.mjtSensor.mjSENS_GYRO), ("imu/accel", mujoco.mjtSensor.mjSENS_ACCELEROMETER)):
        sensor = spec.add_sensor()
        sensor.name = name
        sensor.type = kind
        sensor.objtype = mujoco.mjtObj.mjOBJ_SITE
        sensor.objname = IMU_SITE


def _imu_sensors(model: mujoco.MjModel, link: str) -> ImuSensors:
    return ImuSensors(link, model.site(IMU_SITE).id, int(model.sensor_adr[model.sensor("imu/gyro").id]),
                      int(model.sensor_adr[model.sensor("imu/accel").id]))


def build_model(profile: RobotProfile, scene: bool = False, *, timestep: float = 0.001, passive: bool = True,
                self_collision: bool = True, base: str = "fixed", imu_link: str = IMU_LINK) -> SimModel:
    """Compile the MuJoCo model of ``profile``.

    ``scene`` adds a floor, a table with graspable objects and a bin; ``passive=False`` zeroes the
    URDF's joint damping and friction (pure rigid-body dynamics, e.g. to compare with Pinocchio);
    ``self_collision=False`` skips the self-collision pairs. ``base="floating"``: a free joint on the
    base, units on the locked joints too (reference: the locked angles), a floor under the feet at
    that posture, and an IMU (gyro + accelerometer) on ``imu_link``.
    """
    if not timestep > 0:
        raise ValueError(f"timestep must be positive, got {timestep}")
    joints = sim_joints(profile, base)
    unit = from_params(joints, profile.actuators)
    spec = robot_spec(profile, base)
    floating = base == "floating"
    if floating:
        _add_imu(spec, imu_link)
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.modelname = profile.name
    link_geoms = _name_geoms(spec)
    if not passive:
        for joint in spec.joints:
            joint.damping = np.zeros_like(np.atleast_1d(joint.damping))
            joint.frictionloss = 0.0
    _add_units(spec, joints, unit)
    robot_names = {b.name for b in spec.bodies if b.name != "world"}
    objects: tuple[str, ...] = ()
    soles = sole_height(spec, profile.locked_joints) if floating else None
    if scene:
        objects = add_scene(spec, lowest_point(spec, profile.locked_joints if floating else None), soles)
    elif soles is not None:
        add_floor(spec, soles, gap=0.0)  # the feet start on the floor (the legs then sag a few mm)
    base_model = spec.compile()
    robot_links = [b for b in _body_names_with_geoms(spec) if b in robot_names]
    pairs = self_collision_pairs(profile, base_model, robot_links) if self_collision else []

    _enable_self_collision(spec, link_geoms, robot_links, pairs)
    # then exclude the checked pairs already within the safety margin at the reference posture
    model = spec.compile()
    qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in joints], dtype=int)
    reference = _reference(profile, model, joints)
    data = mujoco.MjData(model)
    data.qpos[qadr] = reference
    mujoco.mj_forward(model, data)
    dropped = _near_pairs(model, data, pairs, link_geoms, float(profile.collision.safety_margin))
    for a, b in dropped:
        spec.add_exclude(bodyname1=a, bodyname2=b)
    if dropped:
        model = spec.compile()
    return replace(_finish(profile, model, joints, unit, reference, robot_names, objects,
                           tuple(p for p in pairs if p not in dropped), tuple(dropped)),
                   base=base, imu=_imu_sensors(model, imu_link) if floating else None,
                   locked={} if floating else dict(profile.locked_joints))


def _reference(profile: RobotProfile, model: mujoco.MjModel, joints: Sequence[str]) -> np.ndarray:
    ref = {**profile.locked_joints, **profile.reference_posture}
    jid = [model.joint(n).id for n in joints]
    lo, hi = _limits(model, jid)
    return np.clip(np.array([ref.get(n, 0.0) for n in joints], dtype=float), lo, hi)


def _finish(profile: RobotProfile, model: mujoco.MjModel, joints: tuple[str, ...], unit: PositionControlUnit,
            reference: np.ndarray, robot_names: set[str], objects: tuple[str, ...],
            pairs: tuple[tuple[str, str], ...], dropped: tuple[tuple[str, str], ...]) -> SimModel:
    jid = [model.joint(n).id for n in joints]
    lo, hi = _limits(model, jid)
    vel = dict(profile.velocity_limits)
    velocity = np.array([vel.get(n, np.inf) for n in joints], dtype=float)
    hands = {}
    for side, hand in profile.hands.items():
        hands[side] = HandJoints(side, tuple(joints.index(j) for j in hand.joints), tuple(hand.open), tuple(hand.closed))
    robot = frozenset(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in robot_names)
    return SimModel(
        model=model, joints=joints,
        qpos_adr=np.array([model.jnt_qposadr[j] for j in jid], dtype=int),
        dof_adr=np.array([model.jnt_dofadr[j] for j in jid], dtype=int),
        actuator_ids=np.array([model.actuator(n).id for n in joints], dtype=int),
        lower=lo, upper=hi, velocity_limit=velocity, unit=unit, hands=hands, reference=reference,
        robot_bodies=robot, objects=objects, self_pairs=pairs, dropped_pairs=dropped,
        locked=dict(profile.locked_joints))
