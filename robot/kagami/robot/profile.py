"""Robot profiles: what a robot is to Kagami, as configuration (one TOML file per robot).

A profile names the robot model (a URDF of the installed ``example-robot-data`` package), which
joints are driven and which are locked, the motion descriptors of the paper's Eqs. 1-4 (human
keypoint -> robot frame), the human->robot scaling, head joints (Section VI), hands (Section V),
self-collision settings (Eqs. 9-16), the CCLIK gains (Eqs. 5-18), per-joint velocity limits and the
parameters of each joint's position control unit.

This module holds the frozen dataclasses only; :mod:`kagami.robot.loader` reads them from TOML and
:mod:`kagami.robot.model` turns a profile into the reduced Pinocchio model.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Literal


class ProfileError(ValueError):
    """A profile that cannot be found or is inconsistent (the message says what and where)."""


@dataclass(frozen=True)
class ActuatorParams:
    """One joint's position control unit: PD gains (N·m/rad, N·m·s/rad) and torque limit (N·m)."""

    kp_position: float
    kv_velocity: float
    torque_limit: float


@dataclass(frozen=True)
class Descriptor:
    """A motion descriptor (paper Eqs. 1-4): a human keypoint tracked by a robot frame.

    The target is ``p = robot_anchor_ref + s * M (p_h - p_h[anchor])`` (see :mod:`kagami.robot.scaling`),
    where ``robot_anchor_ref`` is the robot anchor frame's position at the reference posture, ``s``
    the scale of group ``scale`` and ``M`` the human->robot axis map. ``orientation`` adds a 3-row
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
    axis: tuple[float, ...]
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
    axes: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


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

    @property
    def mimic_joints(self) -> tuple[MimicJoint, ...]:
        """The sim-only finger joints of every hand (see :class:`MimicJoint`)."""
        return tuple(m for h in self.hands.values() for m in h.mimic)
