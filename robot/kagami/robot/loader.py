"""Robot profile files (TOML) -> :class:`~kagami.robot.profile.RobotProfile`, one reader per section.

:func:`load_profile` accepts a shipped robot name (``profiles/<name>.toml``) or a path to any file
of the same format (the sections and keys are documented in ``robot/README.md``). Every reader
checks its section and raises :class:`ProfileError` naming the file and the key. Only files are
read (TOML, and the URDF's XML for joint limits and mimic joints); no Pinocchio.
"""

from __future__ import annotations

import fnmatch
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal, cast

from .fields import floats, get, known, name_pairs
from .files import model_file, profile_file, robots_share
from .profile import (ActuatorParams, CollisionSettings, Descriptor, Gains, Hand, HeadJoints, MimicJoint, ProfileError,
                      RobotProfile, Scaling, ScalingGroup)
from .urdf import urdf_joint_limits, urdf_mimic_joints

Table = Mapping[str, Any]


@dataclass(frozen=True)
class _Model:
    """The ``[model]`` section, its files found."""

    urdf: Path
    srdf: Path | None
    base: Literal["fixed", "floating"]
    base_frame: str


@dataclass(frozen=True)
class _Joints:
    """The ``[joints]`` section."""

    active: tuple[str, ...]
    locked: dict[str, float]
    reference: dict[str, float]


def _model(raw: Table, share: Path, source: Path) -> _Model:
    urdf = model_file(get(raw, "urdf", source, str), share, "urdf", source)
    srdf_rel = get(raw, "srdf", source, str, None)
    srdf = model_file(srdf_rel, share, "srdf", source) if srdf_rel else None
    base = get(raw, "base", source, str, "fixed")
    if base not in ("fixed", "floating"):
        raise ProfileError(f"{source.name}: model.base must be 'fixed' or 'floating', got {base!r}")
    return _Model(urdf, srdf, cast(Literal["fixed", "floating"], base), get(raw, "base_frame", source, str))


def _joints(raw: Table, urdf: Path, movable: set[str], source: Path) -> _Joints:
    active = tuple(get(raw, "active", source, list))
    locked = {k: float(v) for k, v in get(raw, "locked", source, dict, {}).items()}
    reference = {k: float(v) for k, v in get(raw, "reference", source, dict, {}).items()}
    for what, names in (("joints.active", active), ("joints.locked", locked), ("joints.reference", reference)):
        unknown = [n for n in names if n not in movable]
        if unknown:
            raise ProfileError(f"{source.name}: {what} names joints not in {urdf.name}: {', '.join(unknown)}")
    if len(set(active)) != len(active):
        raise ProfileError(f"{source.name}: joints.active repeats names")
    if set(active) & set(locked):
        raise ProfileError(f"{source.name}: joints both active and locked: {', '.join(sorted(set(active) & set(locked)))}")
    if set(reference) - set(active):
        raise ProfileError(f"{source.name}: joints.reference may only name active joints")
    return _Joints(active, locked, reference)


def _head(raw: Table, source: Path) -> HeadJoints:
    head = HeadJoints(pan=get(raw, "pan", source, str, None), tilt=get(raw, "tilt", source, str, None),
                      pan_sign=get(raw, "pan_sign", source, float, 1.0),
                      tilt_sign=get(raw, "tilt_sign", source, float, 1.0))
    known(raw, {"pan", "tilt", "pan_sign", "tilt_sign"}, "[head]", source)
    return head


def _hand_mimic(side: str, raw: Table, joints: tuple[str, ...], urdf: Path, source: Path) -> tuple[MimicJoint, ...]:
    """``[hands.<side>] mimic = true``: the URDF's mimic joints driven by this hand's joints."""
    if "mimic" not in raw:
        return ()
    if not isinstance(raw["mimic"], bool):
        raise ProfileError(f"{source.name}: hands.{side}.mimic must be true or false, got {raw['mimic']!r}")
    if not raw["mimic"]:
        return ()
    found = tuple(m for m in urdf_mimic_joints(urdf) if m.driver in joints)
    if not found:
        raise ProfileError(f"{source.name}: hands.{side}.mimic = true but {urdf.name} has no joint with "
                           f"<mimic joint=...> naming {', '.join(joints)}")
    bad = [m.name for m in found if len(m.axis) != 3 or not any(m.axis)]
    if bad:
        raise ProfileError(f"{source.name}: hands.{side}: mimic joints without a valid axis: {', '.join(bad)}")
    return found


def _hand(side: str, raw: Table, urdf: Path, source: Path) -> Hand:
    known(raw, {"joints", "open", "closed", "mimic"}, f"[hands.{side}]", source)
    joints = tuple(get(raw, "joints", source, list))
    hand = Hand(side, joints, floats(get(raw, "open", source, list), "open", source),
                floats(get(raw, "closed", source, list), "closed", source), _hand_mimic(side, raw, joints, urdf, source))
    if not (len(hand.joints) == len(hand.open) == len(hand.closed)):
        raise ProfileError(f"{source.name}: hands.{side}: joints, open and closed must have the same length")
    return hand


def _hands(raw: Table, urdf: Path, source: Path) -> dict[str, Hand]:
    return {side: _hand(side, h, urdf, source) for side, h in raw.items()}


def _check_driven(head: HeadJoints, hands: Mapping[str, Hand], active: tuple[str, ...], source: Path) -> None:
    """Head and hand joints are driven, so they must be active."""
    for j in list(head.joints) + [j for h in hands.values() for j in h.joints]:
        if j not in active:
            raise ProfileError(f"{source.name}: head/hand joint {j!r} must be listed in joints.active")


def _scaling_group(name: str, raw: Table, source: Path) -> ScalingGroup:
    scale = get(raw, "scale", source, float, None)
    human_length = get(raw, "human_length", source, float)
    if human_length <= 0 or (scale is not None and scale <= 0):
        raise ProfileError(f"{source.name}: scaling group {name!r} needs positive human_length/scale")
    return ScalingGroup(name, name_pairs(get(raw, "human", source, list), f"scaling.groups.{name}.human", source),
                        name_pairs(get(raw, "robot", source, list), f"scaling.groups.{name}.robot", source),
                        human_length, scale)


def _scaling(raw: Table, source: Path) -> Scaling:
    groups = {name: _scaling_group(name, g, source) for name, g in get(raw, "groups", source, dict).items()}
    axes_raw = get(raw, "axes", source, list, [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    if len(axes_raw) != 3:
        raise ProfileError(f"{source.name}: scaling.axes must be a 3x3 matrix")
    axes = tuple(floats(r, "scaling.axes row", source) for r in axes_raw)
    if any(len(r) != 3 for r in axes):
        raise ProfileError(f"{source.name}: scaling.axes must be a 3x3 matrix")
    return Scaling(MappingProxyType(groups), axes)


def _descriptor(i: int, raw: Any, groups: Mapping[str, ScalingGroup], source: Path) -> Descriptor:
    if not isinstance(raw, dict):
        raise ProfileError(f"{source.name}: descriptors[{i}] must be a table")
    desc = Descriptor(name=get(raw, "name", source, str), frame=get(raw, "frame", source, str),
                      anchor=get(raw, "anchor", source, str), robot_anchor=get(raw, "robot_anchor", source, str),
                      scale=get(raw, "scale", source, str), position=get(raw, "position", source, bool, True),
                      orientation=get(raw, "orientation", source, bool, False),
                      weight=get(raw, "weight", source, float, 1.0))
    if not desc.weight > 0:
        raise ProfileError(f"{source.name}: descriptor {desc.name!r} needs a positive weight")
    if desc.scale not in groups:
        raise ProfileError(f"{source.name}: descriptor {desc.name!r} uses unknown scaling group {desc.scale!r}; "
                           f"known: {', '.join(groups)}")
    if not (desc.position or desc.orientation):
        raise ProfileError(f"{source.name}: descriptor {desc.name!r} has neither a position nor an orientation task")
    return desc


def _descriptors(raw: list[Any], groups: Mapping[str, ScalingGroup], source: Path) -> tuple[Descriptor, ...]:
    out = tuple(_descriptor(i, d, groups, source) for i, d in enumerate(raw))
    names = [d.name for d in out]
    if len(set(names)) != len(names):
        raise ProfileError(f"{source.name}: descriptor names repeat")
    return out


def _collision(raw: Table, source: Path) -> CollisionSettings:
    known(raw, {"enabled", "geometry", "safety_margin", "activation_distance", "use_srdf", "disabled_pairs", "links"},
          "[collision]", source)
    collision = CollisionSettings(
        enabled=get(raw, "enabled", source, bool, True), geometry=get(raw, "geometry", source, str, "hull"),
        safety_margin=get(raw, "safety_margin", source, float, 0.01),
        activation_distance=get(raw, "activation_distance", source, float, 0.10),
        use_srdf=get(raw, "use_srdf", source, bool, True),
        disabled_pairs=name_pairs(get(raw, "disabled_pairs", source, list, []), "collision.disabled_pairs", source),
        links=tuple(get(raw, "links", source, list, [])))
    if collision.geometry not in ("hull", "capsule"):
        raise ProfileError(f"{source.name}: collision.geometry must be 'hull' or 'capsule'")
    if not 0 <= collision.safety_margin < collision.activation_distance:
        raise ProfileError(f"{source.name}: need 0 <= collision.safety_margin < collision.activation_distance")
    return collision


def _gains(raw: Table, source: Path) -> Gains:
    defaults = Gains()
    gains = Gains(**{k: get(raw, k, source, float, getattr(defaults, k)) for k in Gains.__dataclass_fields__})
    unknown = set(raw) - set(Gains.__dataclass_fields__)
    if unknown:
        raise ProfileError(f"{source.name}: unknown gains: {', '.join(sorted(unknown))}")
    if min(gains.rate_hz, gains.status_hz, gains.stale_s) <= 0 or gains.damping < 0 or gains.kp < 0:
        raise ProfileError(f"{source.name}: gains must be positive")
    return gains


def _velocity_limits(raw: Table, joints: tuple[str, ...], urdf: Mapping[str, Mapping[str, float]],
                     source: Path) -> dict[str, float]:
    """``[limits]`` velocity keys: per joint the override, else the URDF's limit x scale, capped."""
    scale = get(raw, "velocity_scale", source, float, 1.0)
    vmax = get(raw, "velocity_max", source, float, float("inf"))
    overrides = get(raw, "velocity", source, dict, {})
    out = {}
    for j in joints:
        v = float(overrides[j]) if j in overrides else min(urdf.get(j, {}).get("velocity", vmax) * scale, vmax)
        if not (v > 0 and v != float("inf")):
            raise ProfileError(f"{source.name}: joint {j!r} has no finite positive velocity limit "
                               f"(set limits.velocity_max or limits.velocity.{j})")
        out[j] = v
    return out


def _actuator(raw: Table, base: ActuatorParams | None, where: str, source: Path) -> ActuatorParams:
    def num(k: str) -> float:
        if k in raw:
            return float(get(raw, k, source, float))
        if base is None:
            raise ProfileError(f"{source.name}: {where} needs {k!r}")
        return float(getattr(base, k))
    params = ActuatorParams(num("kp_position"), num("kv_velocity"), num("torque_limit"))
    if min(params.kp_position, params.kv_velocity, params.torque_limit) < 0:
        raise ProfileError(f"{source.name}: {where} values must be >= 0")
    return params


def _joint_actuator(joint: str, default: ActuatorParams, groups: Table, per_joint: Table, source: Path) -> ActuatorParams:
    """The first matching ``groups`` glob over the default, then the joint's own override."""
    params = default
    for pattern, table in groups.items():
        if fnmatch.fnmatchcase(joint, pattern):
            params = _actuator(table, default, f"[actuators.groups.{pattern!r}]", source)
            break
    if joint in per_joint:
        params = _actuator(per_joint[joint], params, f"[actuators.joints.{joint}]", source)
    return params


def _actuators(raw: Table, joints: tuple[str, ...], source: Path) -> dict[str, ActuatorParams]:
    default = _actuator(get(raw, "default", source, dict), None, "[actuators.default]", source)
    groups = get(raw, "groups", source, dict, {})
    per_joint = get(raw, "joints", source, dict, {})
    resolved = {j: _joint_actuator(j, default, groups, per_joint, source) for j in joints}
    unknown = set(per_joint) - set(joints)
    if unknown:
        raise ProfileError(f"{source.name}: [actuators.joints] names joints neither active nor locked: {', '.join(sorted(unknown))}")
    return resolved


def parse_profile(data: Table, source: Path, share: Path | None = None) -> RobotProfile:
    """Build a :class:`RobotProfile` from parsed TOML ``data`` (``source`` names it in errors)."""
    share = share or robots_share()
    model = _model(get(data, "model", source, dict), share, source)
    urdf_limits = urdf_joint_limits(model.urdf)
    joints = _joints(get(data, "joints", source, dict), model.urdf, set(urdf_limits), source)
    head = _head(get(data, "head", source, dict, {}), source)
    hands = _hands(get(data, "hands", source, dict, {}), model.urdf, source)
    _check_driven(head, hands, joints.active, source)
    scaling = _scaling(get(data, "scaling", source, dict), source)
    limits = get(data, "limits", source, dict, {})
    return RobotProfile(
        name=get(data, "name", source, str), description=get(data, "description", source, str, ""),
        urdf_path=model.urdf, package_dirs=(share,), srdf_path=model.srdf, base=model.base, base_frame=model.base_frame,
        active_joints=joints.active, locked_joints=MappingProxyType(joints.locked),
        reference_posture=MappingProxyType(joints.reference), head_joints=head, hands=MappingProxyType(hands),
        descriptors=_descriptors(get(data, "descriptors", source, list), scaling.groups, source), scaling=scaling,
        collision=_collision(get(data, "collision", source, dict, {}), source),
        gains=_gains(get(data, "gains", source, dict, {}), source),
        velocity_limits=MappingProxyType(_velocity_limits(limits, joints.active, urdf_limits, source)),
        position_margin=get(limits, "position_margin", source, float, 0.01),
        actuators=MappingProxyType(_actuators(get(data, "actuators", source, dict),
                                              joints.active + tuple(joints.locked), source)),
        source=source)


def load_profile(name_or_path: str) -> RobotProfile:
    """Load a shipped profile by robot name (``talos``) or any profile file by path.

    Raises :class:`ProfileError` with a clear message (unknown robot: lists the known ones).
    """
    path = profile_file(name_or_path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{path.name}: invalid TOML: {exc}") from None
    return parse_profile(data, path)
