"""The simulated human in front of the depth camera: a skeleton over time and the volumes around it.

Paper Section III's detector sees a person's *surface* in a time-of-flight depth image and must
find the nine descriptor keypoints (head, neck, shoulders, elbows, wrists, waist) inside it. To
render such images we dress a moving skeleton in simple solids:

* **Skeleton** (:data:`SKELETON_POINTS`): the nine descriptors plus hips, knees, ankles and toes,
  in the protocol's human frame (z up, x forward out of the chest, y to the person's left,
  metres, origin on the floor between the feet). :func:`clip_skeleton` takes them from a BVH
  clip (the descriptor mapping of :mod:`kagami.perception.bvh` plus the knee joints,
  :data:`BODY_MAPPINGS`); :func:`synthetic_skeleton` from the procedural demonstrator, whose
  legs stand still (:func:`standing_legs`).
* **Volumes** (:func:`body_volumes`, in the fixed order of :data:`BODY_PLAN`): a sphere head,
  capsules for neck, shoulder girdle, upper arms, forearms, hands, thighs, shins and feet, and
  ellipsoids for chest and pelvis, sized by :class:`BodyShape` (an average adult).

Why limb volumes and not example-robot-data's ``human_description`` meshes: a capsule posed
from two joint positions of the clip is exact to the clip by construction (its axis *is* the
bone, frame by frame) and needs no inverse kinematics, no joint-angle mapping between the BVH
hierarchy and the URDF's, and no bone-length retargeting; the ground-truth keypoints are the
clip's joints themselves. The meshes look more realistic but would need the BVH's joint angles
mapped onto the URDF's joints (different rest poses, axes and segment lengths), which makes the
rendered body and the ground truth disagree by that mapping's error. The detector of Section III
works on silhouettes, closest points and blob fits, for which capsules and ellipsoids give the
same cues (limb skeletons, a torso blob, a head blob).

Volumes are pure data (position, MuJoCo quaternion ``(w, x, y, z)``, MuJoCo size): capsule
``(radius, half_length, 0)`` along its local z, sphere ``(radius, 0, 0)``, ellipsoid semi-axes
``(a, b, c)`` along local x (forward), y (left), z (up). Pure numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from . import bvh
from .synthetic import Demonstrator

SKELETON_POINTS: tuple[str, ...] = bvh.DESCRIPTORS + (
    "left_hip", "right_hip", "left_knee", "right_knee",
    "left_ankle", "right_ankle", "left_toe", "right_toe")
"""Every point the body volumes are built on (the nine descriptors first)."""

KNEES: dict[str, dict[str, str]] = {
    "cmu": {"left_knee": "LeftLeg", "right_knee": "RightLeg"},
    "bandai": {"left_knee": "LowerLeg_L", "right_knee": "LowerLeg_R"},
}
BODY_MAPPINGS: dict[str, dict[str, str]] = {k: {**bvh.MAPPINGS[k], **KNEES[k]} for k in bvh.MAPPINGS}
"""Joint name of every skeleton point per skeleton kind (the bvh descriptor mapping plus knees)."""

Kind = Literal["sphere", "capsule", "ellipsoid"]

_LIMBS: tuple[tuple[str, str, str, str], ...] = (  # volume, from point, to point, radius field of BodyShape
    ("upper_arm", "shoulder", "elbow", "upper_arm_r"),
    ("forearm", "elbow", "wrist", "forearm_r"),
    ("thigh", "hip", "knee", "thigh_r"),
    ("shin", "knee", "ankle", "shin_r"),
    ("foot", "ankle", "toe", "foot_r"),
)

BODY_PLAN: tuple[tuple[str, Kind], ...] = (
    ("head", "sphere"), ("neck", "capsule"), ("shoulders", "capsule"),
    ("chest", "ellipsoid"), ("pelvis", "ellipsoid"),
    *((f"{side}_{name}", "capsule") for side in ("left", "right") for name, *_ in _LIMBS),
    ("left_hand", "capsule"), ("right_hand", "capsule"),
)
"""Name and solid kind of every body volume, in the order :func:`body_volumes` returns them."""


@dataclass(frozen=True)
class BodyShape:
    """Radii and proportions of the volumes, metres (an average adult)."""

    head_r: float = 0.10
    head_above_shoulders: float = 0.18
    """Head centre above the shoulder line, along the neck (see :func:`head_centre`)."""
    neck_r: float = 0.055
    girdle_r: float = 0.055
    chest_depth: float = 0.11
    chest_width_ratio: float = 0.40
    """Chest semi-width as a fraction of the shoulder-joint spacing (the arms hang beside it)."""
    pelvis_depth: float = 0.10
    pelvis_height: float = 0.12
    pelvis_side: float = 0.07
    """Pelvis semi-width beyond each hip joint."""
    upper_arm_r: float = 0.045
    forearm_r: float = 0.037
    hand_r: float = 0.035
    hand_len: float = 0.09
    thigh_r: float = 0.07
    shin_r: float = 0.05
    foot_r: float = 0.04


@dataclass(frozen=True)
class Volume:
    """One solid: MuJoCo geom kind, world position, quaternion (w, x, y, z) and size (3,)."""

    name: str
    kind: Kind
    pos: np.ndarray
    quat: np.ndarray
    size: np.ndarray

    @property
    def rbound(self) -> float:
        """Radius of the bounding sphere about ``pos``."""
        if self.kind == "capsule":
            return float(self.size[0] + self.size[1])
        return float(self.size[0] if self.kind == "sphere" else self.size.max())


# ---------------------------------------------------------------- rotations


def mat_to_quat(m: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> unit quaternion (w, x, y, z) (Shepperd's method)."""
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    out = np.array(q)
    return out / np.linalg.norm(out)


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else fallback


def frame_z(d: np.ndarray) -> np.ndarray:
    """A rotation (columns x, y, z) whose z axis is the unit vector ``d``."""
    e = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = _unit(e - np.dot(e, d) * d, np.array([0.0, 1.0, 0.0]))
    return np.stack([x, np.cross(d, x), d], axis=1)


def frame_up_left(up: np.ndarray, left: np.ndarray) -> np.ndarray:
    """A rotation (columns forward, left, up): z along ``up``, y along ``left`` made orthogonal."""
    z = _unit(up, np.array([0.0, 0.0, 1.0]))
    y = _unit(left - np.dot(left, z) * z, frame_z(z)[:, 1])
    return np.stack([np.cross(y, z), y, z], axis=1)


# ---------------------------------------------------------------- volumes


def capsule(name: str, a: np.ndarray, b: np.ndarray, radius: float) -> Volume:
    """The capsule of ``radius`` whose axis runs from ``a`` to ``b``."""
    d = b - a
    length = float(np.linalg.norm(d))
    axis = _unit(d, np.array([0.0, 0.0, 1.0]))
    return Volume(name, "capsule", 0.5 * (a + b), mat_to_quat(frame_z(axis)),
                  np.array([radius, max(0.5 * length, 1e-4), 0.0]))


def head_centre(p: dict[str, np.ndarray], shape: BodyShape) -> np.ndarray:
    """Head sphere centre: the head point lifted along neck -> head until it lies
    ``shape.head_above_shoulders`` above the shoulder line.

    BVH skeletons put their Head joint at the skull base (about 0.10 m above the shoulders in the
    CMU and Bandai Namco clips), the synthetic demonstrator at the head's centre (0.20 m): the
    rule places the sphere on the skull for both (lifted about 0.08 m for the clips, so their
    Head joint stays inside the 0.10 m sphere; not at all for the demonstrator).
    """
    up = _unit(p["head"] - p["neck"], np.array([0.0, 0.0, 1.0]))
    above = float(np.dot(p["head"] - 0.5 * (p["left_shoulder"] + p["right_shoulder"]), up))
    return p["head"] + min(max(shape.head_above_shoulders - above, 0.0), 0.2) * up


def body_volumes(p: dict[str, np.ndarray], shape: BodyShape = BodyShape()) -> tuple[Volume, ...]:
    """The body's volumes (order of :data:`BODY_PLAN`) around skeleton points ``p`` (name -> (3,))."""
    missing = [n for n in SKELETON_POINTS if n not in p]
    if missing:
        raise ValueError(f"skeleton lacks {', '.join(missing)}")
    shoulder_mid = 0.5 * (p["left_shoulder"] + p["right_shoulder"])
    hip_mid = 0.5 * (p["left_hip"] + p["right_hip"])
    torso = shoulder_mid - p["waist"]
    torso_len = float(np.linalg.norm(torso))
    up = _unit(torso, np.array([0.0, 0.0, 1.0]))
    chest_rot = frame_up_left(up, p["left_shoulder"] - p["right_shoulder"])
    pelvis_rot = frame_up_left(up, p["left_hip"] - p["right_hip"])
    span = float(np.linalg.norm(p["left_shoulder"] - p["right_shoulder"]))
    hip_span = float(np.linalg.norm(p["left_hip"] - p["right_hip"]))
    centre = head_centre(p, shape)
    vols: dict[str, Volume] = {
        "head": Volume("head", "sphere", centre, np.array([1.0, 0.0, 0.0, 0.0]), np.array([shape.head_r, 0.0, 0.0])),
        "neck": capsule("neck", shoulder_mid, centre, shape.neck_r),
        "shoulders": capsule("shoulders", p["right_shoulder"], p["left_shoulder"], shape.girdle_r),
        "chest": Volume("chest", "ellipsoid", p["waist"] + 0.58 * torso, mat_to_quat(chest_rot),
                        np.array([shape.chest_depth, max(shape.chest_width_ratio * span, 0.05),
                                  max(0.45 * torso_len, 0.05)])),
        "pelvis": Volume("pelvis", "ellipsoid", hip_mid, mat_to_quat(pelvis_rot),
                         np.array([shape.pelvis_depth, 0.5 * hip_span + shape.pelvis_side, shape.pelvis_height])),
    }
    for side in ("left", "right"):
        for name, a, b, radius in _LIMBS:
            key = f"{side}_{name}"
            vols[key] = capsule(key, p[f"{side}_{a}"], p[f"{side}_{b}"], getattr(shape, radius))
        wrist = p[f"{side}_wrist"]
        along = _unit(wrist - p[f"{side}_elbow"], np.array([0.0, 0.0, -1.0]))
        vols[f"{side}_hand"] = capsule(f"{side}_hand", wrist, wrist + shape.hand_len * along, shape.hand_r)
    return tuple(vols[name] for name, _ in BODY_PLAN)


# ---------------------------------------------------------------- skeletons over time


class Skeleton(Protocol):
    """Skeleton points (name -> (3,), human frame, metres) at time ``t`` seconds."""

    duration: float | None
    """Seconds of motion (None: endless)."""

    def at(self, t: float) -> dict[str, np.ndarray]: ...


@dataclass(frozen=True)
class ClipSkeleton:
    """A BVH clip's skeleton points at its own frames (F, P, 3), interpolated at any ``t``."""

    names: tuple[str, ...]
    points: np.ndarray
    frame_time: float
    name: str = ""

    @property
    def duration(self) -> float:
        return (self.points.shape[0] - 1) * self.frame_time

    def at(self, t: float) -> dict[str, np.ndarray]:
        row = bvh.interpolate(self.points, self.frame_time, np.array([t]))[0]
        return dict(zip(self.names, row))


def clip_skeleton(clip: bvh.Clip, anchor: Literal["first", "follow"] = "follow") -> ClipSkeleton:
    """The skeleton of a clip (CMU or Bandai Namco naming) in the human frame.

    ``anchor="follow"`` (default) keeps the person on the spot in front of the camera (a walk
    walks in place), ``"first"`` lets them move as recorded (see :func:`bvh.human_points`).
    """
    if clip.kind not in BODY_MAPPINGS:
        raise bvh.BVHError(f"{clip.source or 'BVH'}: unknown skeleton (joints {', '.join(clip.names[:8])}, ...): "
                           "the simulated camera needs CMU or Bandai Namco joint names")
    pts = bvh.human_points(clip, anchor=anchor, mapping=BODY_MAPPINGS[clip.kind])
    stacked = np.stack([pts[n] for n in SKELETON_POINTS], axis=1)
    return ClipSkeleton(SKELETON_POINTS, stacked, clip.frame_time, clip.source)


def standing_legs(waist: np.ndarray, waist_height: float = 1.0) -> dict[str, np.ndarray]:
    """Hips, knees, ankles and toes of a person standing straight under ``waist`` (feet 0.22 m apart)."""
    s = waist_height / 1.0
    base = np.array([waist[0], waist[1], 0.0])
    out: dict[str, np.ndarray] = {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        out[f"{side}_hip"] = np.array([waist[0], waist[1] + sign * 0.09 * s, waist[2] - 0.05 * s])
        out[f"{side}_knee"] = base + np.array([0.02 * s, sign * 0.10 * s, 0.52 * s])
        out[f"{side}_ankle"] = base + np.array([0.0, sign * 0.11 * s, 0.08 * s])
        out[f"{side}_toe"] = base + np.array([0.15 * s, sign * 0.12 * s, 0.02 * s])
    return out


@dataclass(frozen=True)
class SyntheticSkeleton:
    """The procedural demonstrator's upper body on :func:`standing_legs` (endless)."""

    demonstrator: Demonstrator = Demonstrator()
    duration: float | None = None
    name: str = "synthetic"

    def at(self, t: float) -> dict[str, np.ndarray]:
        pts = self.demonstrator.points(t)
        return {**pts, **standing_legs(pts["waist"], self.demonstrator.body.waist_height)}


def synthetic_skeleton(gesture: str = "") -> SyntheticSkeleton:
    """The demonstrator cycling every gesture, or repeating ``gesture``."""
    demo = Demonstrator(gestures=(gesture,)) if gesture else Demonstrator()
    return SyntheticSkeleton(demo, name=f"synthetic:{gesture}" if gesture else "synthetic")
