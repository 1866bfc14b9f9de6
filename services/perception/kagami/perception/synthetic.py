"""Procedural demonstrator: a live body and head source that needs no files.

A standing adult (about 1.75 m; segment lengths of an average adult, see :class:`Body`) performs
gestures in the protocol's human frame (z up, x forward, y to the person's left, metres, origin on
the floor between the feet), giving the paper's body descriptors (Section III: head, neck,
shoulders, elbows, wrists, waist) and head pan/tilt (Section VI).

Each arm is two rigid segments whose *directions* a gesture prescribes as functions of time, so
segment lengths are exact by construction. Gestures (:data:`GESTURES`): ``idle`` (arms hang, body
sways), ``wave`` (right hand up, forearm swings side to side), ``reach_forward`` (both arms
forward), ``raise_both`` (both arms overhead), ``point`` (right arm points forward-right),
``clap`` (hands meet in front of the chest). :class:`Demonstrator` cycles through them (or repeats
one), blending between gestures with a smoothstep over ``blend_s`` seconds (directions are
spherical blends, so lengths stay exact). A slow lateral sway and head motion run
throughout.

Pure numpy: no Zenoh, no OpenCV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .bvh import DESCRIPTORS

GESTURES: tuple[str, ...] = ("idle", "wave", "reach_forward", "raise_both", "point", "clap")


@dataclass(frozen=True)
class Body:
    """Proportions of the demonstrator, metres (an average adult, about 1.75 m tall)."""

    waist_height: float = 1.00
    neck_height: float = 1.45
    head_height: float = 1.62
    shoulder_height: float = 1.42
    shoulder_half_width: float = 0.19
    upper_arm: float = 0.30
    forearm: float = 0.26
    head_forward: float = 0.02


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _dir(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit vector from elevation (up from horizontal) and azimuth (from +x toward +y), degrees."""
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


@dataclass(frozen=True)
class ArmPose:
    """Directions of the upper arm and forearm (unit vectors, human frame)."""

    upper: np.ndarray
    fore: np.ndarray


def _mirror(pose: ArmPose) -> ArmPose:
    """The same pose for the other arm (reflect y)."""
    flip = np.array([1.0, -1.0, 1.0])
    return ArmPose(pose.upper * flip, pose.fore * flip)


def _rest(t: float) -> ArmPose:
    """Left arm hanging, slightly away from the body, forearm a little forward."""
    return ArmPose(_dir(-84.0, 95.0), _dir(-72.0, 30.0))



def _gesture_idle(t: float) -> tuple[ArmPose, ArmPose]:
    swing = 3.0 * math.sin(2 * math.pi * 0.25 * t)
    left = ArmPose(_dir(-84.0 + swing, 95.0), _dir(-72.0 + swing, 30.0))
    return left, _mirror(ArmPose(_dir(-84.0 - swing, 95.0), _dir(-72.0 - swing, 30.0)))


def _gesture_wave(t: float) -> tuple[ArmPose, ArmPose]:
    """Right upper arm out to the side, forearm up, swinging ±25° at 1.5 Hz."""
    psi = math.radians(25.0) * math.sin(2 * math.pi * 1.5 * t)
    right = ArmPose(_dir(-5.0, -80.0), _unit(np.array([0.2, -math.sin(psi), math.cos(psi)])))
    return _rest(t), right


def _gesture_reach(t: float) -> tuple[ArmPose, ArmPose]:
    reach = 5.0 * math.sin(2 * math.pi * 0.3 * t)
    left = ArmPose(_dir(reach, 10.0), _dir(reach + 3.0, 5.0))
    return left, _mirror(left)


def _gesture_raise(t: float) -> tuple[ArmPose, ArmPose]:
    left = ArmPose(_dir(72.0, 80.0), _dir(80.0, 60.0))
    return left, _mirror(left)


def _gesture_point(t: float) -> tuple[ArmPose, ArmPose]:
    right = ArmPose(_dir(8.0, -30.0), _dir(10.0, -28.0))
    return _rest(t), right


def _gesture_clap(t: float, body: Body = Body()) -> tuple[ArmPose, ArmPose]:
    """Upper arms forward-down, forearms swing so the wrists meet at y = 0 (1.2 Hz)."""
    upper = _dir(-40.0, 15.0)
    elbow_y = body.shoulder_half_width + body.upper_arm * upper[1]
    gap = 0.15 * (1.0 + math.cos(2 * math.pi * 1.2 * t))  # wrist distance from midline: 0 .. 0.3 m
    el = math.radians(15.0)
    s = (gap / 2.0 + 0.02 - elbow_y) / (body.forearm * math.cos(el))
    az = math.degrees(math.asin(max(-1.0, min(1.0, s))))
    left = ArmPose(upper, _dir(15.0, az))
    return left, _mirror(left)


_GESTURE_FN: dict[str, Callable[[float], tuple[ArmPose, ArmPose]]] = {
    "idle": _gesture_idle, "wave": _gesture_wave, "reach_forward": _gesture_reach,
    "raise_both": _gesture_raise, "point": _gesture_point, "clap": _gesture_clap,
}


def arm_poses(gesture: str, t: float) -> tuple[ArmPose, ArmPose]:
    """(left, right) arm directions of ``gesture`` at time ``t`` (seconds into the gesture)."""
    try:
        return _GESTURE_FN[gesture](t)
    except KeyError:
        raise ValueError(f"unknown gesture {gesture!r}; known: {', '.join(GESTURES)}") from None


def smoothstep(x: float) -> float:
    """0 for x <= 0, 1 for x >= 1, C1-smooth in between (3x² - 2x³)."""
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


def _blend(a: np.ndarray, b: np.ndarray, w: float) -> np.ndarray:
    """Spherical linear interpolation of unit vectors (uniform angular speed in ``w``)."""
    dot = float(np.clip(np.dot(a, b), -1.0, 1.0))
    angle = math.acos(dot)
    if angle < 1e-9:
        return b.copy()
    if math.pi - angle < 1e-6:  # opposite: turn about any perpendicular axis
        perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        perp /= np.linalg.norm(perp)
        return math.cos(w * math.pi) * a + math.sin(w * math.pi) * perp
    s = math.sin(angle)
    return (math.sin((1.0 - w) * angle) * a + math.sin(w * angle) * b) / s


def blend_arms(a: ArmPose, b: ArmPose, w: float) -> ArmPose:
    return ArmPose(_blend(a.upper, b.upper, w), _blend(a.fore, b.fore, w))


def body_points(left: ArmPose, right: ArmPose, sway: float, body: Body = Body()) -> dict[str, np.ndarray]:
    """Descriptor positions for the given arm directions and lateral sway (metres)."""
    shift = np.array([0.0, sway, 0.0])
    pts: dict[str, np.ndarray] = {
        "waist": np.array([0.0, 0.4 * sway, body.waist_height]),
        "neck": np.array([0.0, 0.0, body.neck_height]) + shift,
        "head": np.array([body.head_forward, 0.0, body.head_height]) + shift,
    }
    for side, arm, sign in (("left", left, 1.0), ("right", right, -1.0)):
        shoulder = np.array([0.0, sign * body.shoulder_half_width, body.shoulder_height]) + shift
        elbow = shoulder + body.upper_arm * arm.upper
        pts[f"{side}_shoulder"] = shoulder
        pts[f"{side}_elbow"] = elbow
        pts[f"{side}_wrist"] = elbow + body.forearm * arm.fore
    return pts


def head_angles(t: float) -> tuple[float, float]:
    """Synthetic head pan/tilt (radians): pan ±0.35 rad over 7 s, tilt ±0.15 rad over 5 s."""
    return 0.35 * math.sin(2 * math.pi * t / 7.0), 0.15 * math.sin(2 * math.pi * t / 5.0)


@dataclass(frozen=True)
class Demonstrator:
    """Cycles through ``gestures`` (each ``hold_s`` seconds, blended over ``blend_s``)."""

    gestures: tuple[str, ...] = GESTURES
    hold_s: float = 4.0
    blend_s: float = 1.0
    sway_m: float = 0.02
    body: Body = Body()

    def __post_init__(self) -> None:
        if not self.gestures:
            raise ValueError("at least one gesture is needed")
        for g in self.gestures:
            if g not in _GESTURE_FN:
                raise ValueError(f"unknown gesture {g!r}; known: {', '.join(GESTURES)}")
        if not (self.hold_s > 0 and 0 <= self.blend_s <= self.hold_s):
            raise ValueError("need hold_s > 0 and 0 <= blend_s <= hold_s")

    def gesture_at(self, t: float) -> str:
        return self.gestures[int(math.floor(max(t, 0.0) / self.hold_s)) % len(self.gestures)]

    def arms(self, t: float) -> tuple[ArmPose, ArmPose]:
        """Arm directions at time ``t``: the current gesture, blended from the previous one."""
        t = max(t, 0.0)
        k = int(math.floor(t / self.hold_s))
        local = t - k * self.hold_s
        cur = arm_poses(self.gestures[k % len(self.gestures)], t)
        if k == 0 or self.blend_s == 0 or local >= self.blend_s or len(self.gestures) == 1:
            return cur
        prev = arm_poses(self.gestures[(k - 1) % len(self.gestures)], t)
        w = smoothstep(local / self.blend_s)
        return blend_arms(prev[0], cur[0], w), blend_arms(prev[1], cur[1], w)

    def points(self, t: float) -> dict[str, np.ndarray]:
        """Descriptor positions (name -> (3,)) at time ``t``, human frame, metres."""
        left, right = self.arms(t)
        sway = self.sway_m * math.sin(2 * math.pi * 0.2 * t)
        return body_points(left, right, sway, self.body)

    def sample(self, t: float) -> np.ndarray:
        """Descriptor positions (9, 3) in :data:`~kagami.perception.bvh.DESCRIPTORS` order."""
        pts = self.points(t)
        return np.stack([pts[n] for n in DESCRIPTORS])

    def head(self, t: float) -> tuple[float, float]:
        return head_angles(t)
