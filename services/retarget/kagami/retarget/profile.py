"""Robot profiles: what a robot is to Kagami, as configuration (one TOML file per robot).

A profile names the robot model (a URDF of the installed ``example-robot-data`` package), which
joints are driven and which are locked, the motion descriptors of the paper's Eqs. 1-4 (human
keypoint -> robot frame), the human->robot scaling, head joints (Section VI), hands (Section V),
self-collision settings (Eqs. 9-16), the CCLIK gains (Eqs. 5-18), per-joint velocity limits and the
parameters of each joint's position control unit. Profiles live in ``profiles/<name>.toml`` next to
this module; :func:`load_profile` accepts such a name or a path to any file of the same format.

This module only reads files (TOML, and the URDF's XML for velocity limits); it does not import
Pinocchio. :func:`build_model` (in :mod:`kagami.retarget.model`) turns a profile into the reduced
Pinocchio model and its collision model.
"""

from __future__ import annotations

import fnmatch
import importlib.metadata
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

PROFILE_DIR = Path(__file__).resolve().parent / "profiles"
HUMAN_KEYPOINTS: tuple[str, ...] = ("head", "neck", "left_shoulder", "right_shoulder", "left_elbow",
                                    "right_elbow", "left_wrist", "right_wrist", "waist")
"""Keypoint names the perception stream provides (messages.BodyKeypoints)."""


class ProfileError(ValueError):
    """A profile that cannot be found or is inconsistent (the message says what and where)."""


# ---------------------------------------------------------------- parts of a profile

@dataclass(frozen=True)
class ActuatorParams:
    """One joint's position control unit: PD gains (N·m/rad, N·m·s/rad) and torque limit (N·m)."""

    kp_position: float
    kv_velocity: float
    torque_limit: float


@dataclass(frozen=True)
class Descriptor:
    """A motion descriptor (paper Eqs. 1-4): a human keypoint tracked by a robot frame.

    The target is ``p = robot_anchor_ref + s * M (p_h - p_h[anchor])`` (see :mod:`scaling`), where
    ``robot_anchor_ref`` is the robot anchor frame's position at the reference posture, ``s`` the
    scale of group ``scale`` and ``M`` the human->robot axis map. ``orientation`` adds a 3-row
    angular task holding the frame's reference orientation.
    """

    name: str
    frame: str
    anchor: str
    robot_anchor: str
    scale: str
    position: bool = True
    orientation: bool = False
    weight: float = 1.0
    """Task weight: this descriptor's rows of J and of v_d + K_p e are scaled by it (beyond the paper:
    a low weight lets the elbows shape the arm without pulling the hands off their targets)."""


@dataclass(frozen=True)
class HeadJoints:
    """Head pan/tilt joints (Section VI). ``None`` when the robot has no such joint.

    joint angle = sign * operator angle (HeadPose: pan > 0 to the left, tilt > 0 up).
    """

    pan: str | None = None
    tilt: str | None = None
    pan_sign: float = 1.0
    tilt_sign: float = 1.0

    @property
    def joints(self) -> tuple[str, ...]:
        return tuple(j for j in (self.pan, self.tilt) if j is not None)


@dataclass(frozen=True)
class MimicJoint:
    """A URDF joint with ``<mimic joint=driver multiplier offset>``: q = offset + multiplier * q_driver.

    Only the sim moves it (``[hands.<side>] mimic = true``): retargeting and the servo keep the URDF's
    kinematics (Talos' ``talos_reduced.urdf`` has its finger joints ``fixed``, mimic tag kept).
    ``axis`` is in the joint (= child link) frame; ``lower``/``upper`` are the URDF limits (or None).
    """

    name: str
    child: str
    driver: str
    multiplier: float
    offset: float
    axis: tuple[float, float, float]
    lower: float | None = None
    upper: float | None = None


@dataclass(frozen=True)
class Hand:
    """One hand's joints and their open/closed values (closure 0 -> open, 1 -> closed)."""

    side: str
    joints: tuple[str, ...]
    open: tuple[float, ...]
    closed: tuple[float, ...]
    mimic: tuple[MimicJoint, ...] = ()
    """Finger joints coupled to :attr:`joints` (sim only, see :class:`MimicJoint`)."""

    def at(self, closure: float) -> tuple[float, ...]:
        """Joint values at ``closure`` in [0, 1] (linear between open and closed)."""
        c = min(1.0, max(0.0, closure))
        return tuple(o + c * (k - o) for o, k in zip(self.open, self.closed))


@dataclass(frozen=True)
class ScalingGroup:
    """Scale of one limb: robot chain length / human chain length (overridable by ``scale``)."""

    name: str
    human_segments: tuple[tuple[str, str], ...]
    robot_segments: tuple[tuple[str, str], ...]
    human_length: float
    scale: float | None = None


@dataclass(frozen=True)
class Scaling:
    """Human->robot mapping: ``axes`` is the 3x3 map from human-frame to robot-frame vectors."""

    groups: Mapping[str, ScalingGroup]
    axes: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class CollisionSettings:
    """Self-collision (Eqs. 9-16): convex hulls or capsules per link, pair filter, margins (m)."""

    enabled: bool = True
    geometry: Literal["hull", "capsule"] = "hull"
    safety_margin: float = 0.01
    activation_distance: float = 0.10
    use_srdf: bool = True
    disabled_pairs: tuple[tuple[str, str], ...] = ()
    links: tuple[str, ...] = ()
    """Links whose geometry is checked (glob patterns); empty = every link with geometry."""


@dataclass(frozen=True)
class Gains:
    """CCLIK gains: damping λ (Eq. 6), Kp (Eq. 5), α, β, ρ (Eq. 12), loop and status rates."""

    damping: float = 0.05
    kp: float = 40.0
    kp_orientation: float = 10.0
    alpha: float = 20.0
    beta: float = 1.0
    rho: float = 0.1
    rate_hz: float = 200.0
    status_hz: float = 5.0
    stale_s: float = 0.25
    selection_hold_weight: float = 1.0e6
    """Weight factor of joints outside the speech-selected descriptor's chain (Section V)."""


@dataclass(frozen=True)
class RobotProfile:
    """Everything Kagami needs to know about one robot (see the module docstring)."""

    name: str
    description: str
    urdf_path: Path
    package_dirs: tuple[Path, ...]
    srdf_path: Path | None
    base: Literal["fixed", "floating"]
    base_frame: str
    active_joints: tuple[str, ...]
    locked_joints: Mapping[str, float]
    reference_posture: Mapping[str, float]
    head_joints: HeadJoints
    hands: Mapping[str, Hand]
    descriptors: tuple[Descriptor, ...]
    scaling: Scaling
    collision: CollisionSettings
    gains: Gains
    velocity_limits: Mapping[str, float]
    position_margin: float
    actuators: Mapping[str, ActuatorParams]
    source: Path = field(compare=False)

    @cached_property
    def hand_joints(self) -> tuple[str, ...]:
        return tuple(j for h in self.hands.values() for j in h.joints)

    @cached_property
    def ik_joints(self) -> tuple[str, ...]:
        """Active joints driven by CCLIK: active minus head and hand joints (in profile order)."""
        skip = set(self.head_joints.joints) | set(self.hand_joints)
        return tuple(j for j in self.active_joints if j not in skip)

    @cached_property
    def reference_joints(self) -> tuple[str, ...]:
        """Joints carried by JointReference: IK joints then head joints (hands go via the servo)."""
        skip = set(self.hand_joints)
        return tuple(j for j in self.active_joints if j not in skip)


# ---------------------------------------------------------------- finding files

def robots_share() -> Path:
    """The ``share`` folder of the installed example-robot-data (holds ``example-robot-data/``)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ProfileError("the example-robot-data package is not installed") from None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise ProfileError(f"example-robot-data is installed but has no robots folder under {share}")
    return share


def list_profiles() -> list[str]:
    """Names of the profiles shipped with the service."""
    return sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))


def _profile_file(name_or_path: str) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or "/" in name_or_path or "\\" in name_or_path:
        if not candidate.is_file():
            raise ProfileError(f"robot profile file {name_or_path!r} does not exist")
        return candidate.resolve()
    path = PROFILE_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise ProfileError(f"unknown robot {name_or_path!r}; known robots: {', '.join(list_profiles())} "
                           f"(or pass a path to a profile .toml)")
    return path


def _model_file(rel: str, share: Path, what: str, source: Path) -> Path:
    """A model file named relative to example-robot-data's robots folder (or absolute)."""
    p = Path(rel)
    if not p.is_absolute():
        p = share / "example-robot-data" / "robots" / rel
    if not p.is_file():
        raise ProfileError(f"{source.name}: {what} {rel!r} not found (looked for {p})")
    return p


# ---------------------------------------------------------------- parsing

def _get(table: Mapping[str, Any], key: str, source: Path, kind: type | tuple[type, ...], default: Any = ...) -> Any:
    if key not in table:
        if default is ...:
            raise ProfileError(f"{source.name}: missing required key {key!r}")
        return default
    value = table[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind):
        raise ProfileError(f"{source.name}: {key!r} must be {getattr(kind, '__name__', kind)}, got {value!r}")
    return value


def _floats(values: Any, what: str, source: Path) -> tuple[float, ...]:
    if not isinstance(values, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                               for v in values):
        raise ProfileError(f"{source.name}: {what} must be a list of numbers, got {values!r}")
    return tuple(float(v) for v in values)


def _pairs(values: Any, what: str, source: Path) -> tuple[tuple[str, str], ...]:
    if not isinstance(values, list) or not all(isinstance(p, list) and len(p) == 2 and all(isinstance(s, str) for s in p)
                                               for p in values):
        raise ProfileError(f"{source.name}: {what} must be a list of [name, name] pairs")
    return tuple((a, b) for a, b in values)


def urdf_joint_limits(urdf: Path) -> dict[str, dict[str, float]]:
    """Per-joint ``lower``/``upper``/``velocity``/``effort`` from the URDF's <limit> elements."""
    out: dict[str, dict[str, float]] = {}
    for joint in ET.parse(urdf).getroot().iter("joint"):
        limit = joint.find("limit")
        if limit is None:
            continue
        out[joint.get("name", "")] = {k: float(v) for k, v in limit.attrib.items()
                                      if k in ("lower", "upper", "velocity", "effort")}
    return out


def urdf_mimic_joints(urdf: Path) -> tuple[MimicJoint, ...]:
    """Every URDF joint carrying a ``<mimic>`` tag (fixed or not), in file order."""
    out = []
    for joint in ET.parse(urdf).getroot().findall("joint"):
        mimic = joint.find("mimic")
        if mimic is None or joint.find("child") is None:
            continue
        ax = joint.find("axis")
        axis = tuple(float(v) for v in (ax.get("xyz", "1 0 0") if ax is not None else "1 0 0").split())
        lim = joint.find("limit")
        lower = float(lim.get("lower")) if lim is not None and lim.get("lower") is not None else None
        upper = float(lim.get("upper")) if lim is not None and lim.get("upper") is not None else None
        out.append(MimicJoint(name=joint.get("name", ""), child=joint.find("child").get("link", ""),  # type: ignore[union-attr]
                              driver=mimic.get("joint", ""), multiplier=float(mimic.get("multiplier", "1")),
                              offset=float(mimic.get("offset", "0")), axis=axis,  # type: ignore[arg-type]
                              lower=lower, upper=upper))
    return tuple(out)


def _known(table: Mapping[str, Any], allowed: set[str], where: str, source: Path) -> None:
    """A typo in a key must not silently switch a setting off: unknown keys are an error."""
    unknown = set(table) - allowed
    if unknown:
        raise ProfileError(f"{source.name}: unknown key(s) in {where}: {', '.join(sorted(unknown))} "
                           f"(known: {', '.join(sorted(allowed))})")


def _hand_mimic(side: str, h: Mapping[str, Any], joints: tuple[str, ...], urdf: Path,
                source: Path) -> tuple[MimicJoint, ...]:
    """``[hands.<side>] mimic = true``: the URDF's mimic joints driven by this hand's joints."""
    if "mimic" not in h:
        return ()
    if not isinstance(h["mimic"], bool):
        raise ProfileError(f"{source.name}: hands.{side}.mimic must be true or false, got {h['mimic']!r}")
    if not h["mimic"]:
        return ()
    found = tuple(m for m in urdf_mimic_joints(urdf) if m.driver in joints)
    if not found:
        raise ProfileError(f"{source.name}: hands.{side}.mimic = true but {urdf.name} has no joint with "
                           f"<mimic joint=...> naming {', '.join(joints)}")
    bad = [m.name for m in found if len(m.axis) != 3 or not any(m.axis)]
    if bad:
        raise ProfileError(f"{source.name}: hands.{side}: mimic joints without a valid axis: {', '.join(bad)}")
    return found


def _actuator(table: Mapping[str, Any], base: ActuatorParams | None, where: str, source: Path) -> ActuatorParams:
    def num(k: str) -> float:
        if k in table:
            return float(_get(table, k, source, float))
        if base is None:
            raise ProfileError(f"{source.name}: {where} needs {k!r}")
        return getattr(base, k)
    params = ActuatorParams(num("kp_position"), num("kv_velocity"), num("torque_limit"))
    if min(params.kp_position, params.kv_velocity, params.torque_limit) < 0:
        raise ProfileError(f"{source.name}: {where} values must be >= 0")
    return params


def _actuators(raw: Mapping[str, Any], joints: tuple[str, ...], source: Path) -> dict[str, ActuatorParams]:
    default = _actuator(_get(raw, "default", source, dict), None, "[actuators.default]", source)
    groups = _get(raw, "groups", source, dict, {})
    per_joint = _get(raw, "joints", source, dict, {})
    resolved = {}
    for j in joints:
        params = default
        for pattern, table in groups.items():
            if fnmatch.fnmatchcase(j, pattern):
                params = _actuator(table, default, f"[actuators.groups.{pattern!r}]", source)
                break
        if j in per_joint:
            params = _actuator(per_joint[j], params, f"[actuators.joints.{j}]", source)
        resolved[j] = params
    unknown = set(per_joint) - set(joints)
    if unknown:
        raise ProfileError(f"{source.name}: [actuators.joints] names non-active joints: {', '.join(sorted(unknown))}")
    return resolved


def _descriptors(raw: list[Any], source: Path, groups: Mapping[str, ScalingGroup]) -> tuple[Descriptor, ...]:
    out = []
    for i, d in enumerate(raw):
        if not isinstance(d, dict):
            raise ProfileError(f"{source.name}: descriptors[{i}] must be a table")
        desc = Descriptor(name=_get(d, "name", source, str), frame=_get(d, "frame", source, str),
                          anchor=_get(d, "anchor", source, str), robot_anchor=_get(d, "robot_anchor", source, str),
                          scale=_get(d, "scale", source, str), position=_get(d, "position", source, bool, True),
                          orientation=_get(d, "orientation", source, bool, False),
                          weight=_get(d, "weight", source, float, 1.0))
        if not desc.weight > 0:
            raise ProfileError(f"{source.name}: descriptor {desc.name!r} needs a positive weight")
        if desc.scale not in groups:
            raise ProfileError(f"{source.name}: descriptor {desc.name!r} uses unknown scaling group {desc.scale!r}; "
                               f"known: {', '.join(groups)}")
        if not (desc.position or desc.orientation):
            raise ProfileError(f"{source.name}: descriptor {desc.name!r} has neither a position nor an orientation task")
        out.append(desc)
    names = [d.name for d in out]
    if len(set(names)) != len(names):
        raise ProfileError(f"{source.name}: descriptor names repeat")
    return tuple(out)


def _scaling(raw: Mapping[str, Any], source: Path) -> Scaling:
    groups = {}
    for name, g in _get(raw, "groups", source, dict).items():
        scale = _get(g, "scale", source, float, None)
        human_length = _get(g, "human_length", source, float)
        if human_length <= 0 or (scale is not None and scale <= 0):
            raise ProfileError(f"{source.name}: scaling group {name!r} needs positive human_length/scale")
        groups[name] = ScalingGroup(name, _pairs(_get(g, "human", source, list), f"scaling.groups.{name}.human", source),
                                    _pairs(_get(g, "robot", source, list), f"scaling.groups.{name}.robot", source),
                                    human_length, scale)
    axes_raw = _get(raw, "axes", source, list, [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    if len(axes_raw) != 3:
        raise ProfileError(f"{source.name}: scaling.axes must be a 3x3 matrix")
    axes = tuple(_floats(r, "scaling.axes row", source) for r in axes_raw)
    if any(len(r) != 3 for r in axes):
        raise ProfileError(f"{source.name}: scaling.axes must be a 3x3 matrix")
    return Scaling(MappingProxyType(groups), axes)  # type: ignore[arg-type]


def _velocity_limits(raw: Mapping[str, Any], joints: tuple[str, ...], urdf: dict[str, dict[str, float]],
                     source: Path) -> dict[str, float]:
    scale = _get(raw, "velocity_scale", source, float, 1.0)
    vmax = _get(raw, "velocity_max", source, float, float("inf"))
    overrides = _get(raw, "velocity", source, dict, {})
    out = {}
    for j in joints:
        if j in overrides:
            v = float(overrides[j])
        else:
            v = min(urdf.get(j, {}).get("velocity", vmax) * scale, vmax)
        if not (v > 0 and v != float("inf")):
            raise ProfileError(f"{source.name}: joint {j!r} has no finite positive velocity limit "
                               f"(set limits.velocity_max or limits.velocity.{j})")
        out[j] = v
    return out


def parse_profile(data: Mapping[str, Any], source: Path, share: Path | None = None) -> RobotProfile:
    """Build a :class:`RobotProfile` from parsed TOML ``data`` (``source`` names it in errors)."""
    share = share or robots_share()
    model = _get(data, "model", source, dict)
    urdf_path = _model_file(_get(model, "urdf", source, str), share, "urdf", source)
    srdf_rel = _get(model, "srdf", source, str, None)
    srdf_path = _model_file(srdf_rel, share, "srdf", source) if srdf_rel else None
    base = _get(model, "base", source, str, "fixed")
    if base not in ("fixed", "floating"):
        raise ProfileError(f"{source.name}: model.base must be 'fixed' or 'floating', got {base!r}")

    joints = _get(data, "joints", source, dict)
    active = tuple(_get(joints, "active", source, list))
    locked = {k: float(v) for k, v in _get(joints, "locked", source, dict, {}).items()}
    reference = {k: float(v) for k, v in _get(joints, "reference", source, dict, {}).items()}
    urdf_limits = urdf_joint_limits(urdf_path)
    movable = set(urdf_limits)
    for what, names in (("joints.active", active), ("joints.locked", locked), ("joints.reference", reference)):
        unknown = [n for n in names if n not in movable]
        if unknown:
            raise ProfileError(f"{source.name}: {what} names joints not in {urdf_path.name}: {', '.join(unknown)}")
    if len(set(active)) != len(active):
        raise ProfileError(f"{source.name}: joints.active repeats names")
    if set(active) & set(locked):
        raise ProfileError(f"{source.name}: joints both active and locked: {', '.join(sorted(set(active) & set(locked)))}")
    if set(reference) - set(active):
        raise ProfileError(f"{source.name}: joints.reference may only name active joints")

    head_raw = _get(data, "head", source, dict, {})
    head = HeadJoints(pan=_get(head_raw, "pan", source, str, None), tilt=_get(head_raw, "tilt", source, str, None),
                      pan_sign=_get(head_raw, "pan_sign", source, float, 1.0),
                      tilt_sign=_get(head_raw, "tilt_sign", source, float, 1.0))
    hands = {}
    _known(head_raw, {"pan", "tilt", "pan_sign", "tilt_sign"}, "[head]", source)
    for side, h in _get(data, "hands", source, dict, {}).items():
        _known(h, {"joints", "open", "closed", "mimic"}, f"[hands.{side}]", source)
        hand = Hand(side, tuple(_get(h, "joints", source, list)), _floats(_get(h, "open", source, list), "open", source),
                    _floats(_get(h, "closed", source, list), "closed", source))
        hand = Hand(hand.side, hand.joints, hand.open, hand.closed,
                    _hand_mimic(side, h, hand.joints, urdf_path, source))
        if not (len(hand.joints) == len(hand.open) == len(hand.closed)):
            raise ProfileError(f"{source.name}: hands.{side}: joints, open and closed must have the same length")
        hands[side] = hand
    for j in list(head.joints) + [j for h in hands.values() for j in h.joints]:
        if j not in active:
            raise ProfileError(f"{source.name}: head/hand joint {j!r} must be listed in joints.active")

    scaling = _scaling(_get(data, "scaling", source, dict), source)
    descriptors = _descriptors(_get(data, "descriptors", source, list), source, scaling.groups)
    col = _get(data, "collision", source, dict, {})
    _known(col, {"enabled", "geometry", "safety_margin", "activation_distance", "use_srdf", "disabled_pairs", "links"},
           "[collision]", source)
    collision = CollisionSettings(
        enabled=_get(col, "enabled", source, bool, True), geometry=_get(col, "geometry", source, str, "hull"),
        safety_margin=_get(col, "safety_margin", source, float, 0.01),
        activation_distance=_get(col, "activation_distance", source, float, 0.10),
        use_srdf=_get(col, "use_srdf", source, bool, True),
        disabled_pairs=_pairs(_get(col, "disabled_pairs", source, list, []), "collision.disabled_pairs", source),
        links=tuple(_get(col, "links", source, list, [])))
    if collision.geometry not in ("hull", "capsule"):
        raise ProfileError(f"{source.name}: collision.geometry must be 'hull' or 'capsule'")
    if not 0 <= collision.safety_margin < collision.activation_distance:
        raise ProfileError(f"{source.name}: need 0 <= collision.safety_margin < collision.activation_distance")

    g = _get(data, "gains", source, dict, {})
    defaults = Gains()
    gains = Gains(**{k: _get(g, k, source, float, getattr(defaults, k)) for k in Gains.__dataclass_fields__})
    unknown_gains = set(g) - set(Gains.__dataclass_fields__)
    if unknown_gains:
        raise ProfileError(f"{source.name}: unknown gains: {', '.join(sorted(unknown_gains))}")
    if min(gains.rate_hz, gains.status_hz, gains.stale_s) <= 0 or gains.damping < 0 or gains.kp < 0:
        raise ProfileError(f"{source.name}: gains must be positive")

    limits = _get(data, "limits", source, dict, {})
    velocity = _velocity_limits(limits, active, urdf_limits, source)
    actuators = _actuators(_get(data, "actuators", source, dict), active, source)
    return RobotProfile(
        name=_get(data, "name", source, str), description=_get(data, "description", source, str, ""),
        urdf_path=urdf_path, package_dirs=(share,), srdf_path=srdf_path, base=base,  # type: ignore[arg-type]
        base_frame=_get(model, "base_frame", source, str), active_joints=active,
        locked_joints=MappingProxyType(locked), reference_posture=MappingProxyType(reference),
        head_joints=head, hands=MappingProxyType(hands), descriptors=descriptors, scaling=scaling,
        collision=collision, gains=gains, velocity_limits=MappingProxyType(velocity),
        position_margin=_get(limits, "position_margin", source, float, 0.01),
        actuators=MappingProxyType(actuators), source=source)


def load_profile(name_or_path: str) -> RobotProfile:
    """Load a shipped profile by robot name (``talos``) or any profile file by path.

    Raises :class:`ProfileError` with a clear message (unknown robot: lists the known ones).
    """
    path = _profile_file(name_or_path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{path.name}: invalid TOML: {exc}") from None
    return parse_profile(data, path)


def build_model(profile: RobotProfile):  # noqa: ANN201 - returns kagami.retarget.model.RobotModel
    """The reduced Pinocchio model (locked joints removed, base fixed) plus collision model.

    Thin re-export of :func:`kagami.retarget.model.build_model` so users need one import.
    """
    from .model import build_model as _build

    return _build(profile)


def srdf_disabled_pairs(srdf: Path | str | None) -> set[frozenset[str]]:
    """``<disable_collisions link1 link2>`` link pairs of an SRDF file (empty without one)."""
    if srdf is None:
        return set()
    return {frozenset((el.get("link1", ""), el.get("link2", "")))
            for el in ET.parse(srdf).getroot().iter("disable_collisions")}
