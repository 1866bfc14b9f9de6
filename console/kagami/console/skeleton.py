"""The human keypoint skeleton scaled into the robot's frame, and the targets of speech nudges.

Keypoints (paper Sec. III) arrive in the ``human`` frame (z up, x out of the chest, y to the
person's left). Retargeting maps each motion descriptor about an anchor keypoint (the shoulder)::

    p_r = a_robot + s * M (p_h - p_h[anchor])

(``kagami.robot.scaling``). The console draws the whole skeleton with the same map, using the
mean limb scale and the midpoint of the anchors, so the drawn wrists sit where retargeting aims
the robot's hands. The descriptor targets p_r themselves come from the retarget maps; a speech
nudge (Sec. V) moves one of them to p_d = p_r + Δp (Δp in the robot base frame).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from kagami.protocol import BodyKeypoints, TaskFrame

BONES: tuple[tuple[str, str], ...] = (
    ("head", "neck"), ("neck", "left_shoulder"), ("neck", "right_shoulder"),
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"), ("neck", "waist"),
    ("waist", "left_hip"), ("waist", "right_hip"), ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
)
"""Skeleton edges between descriptor names; edges with a missing end are skipped."""

MIN_CONFIDENCE = 0.2
"""Keypoints below this confidence are not drawn."""


class DescriptorMapLike(Protocol):
    """What the console needs of ``kagami.robot.scaling.DescriptorMap``."""

    scale: float
    robot_anchor: np.ndarray
    axes: np.ndarray

    @property
    def descriptor(self): ...  # noqa: ANN201 - has .name and .anchor

    def target(self, p_h: np.ndarray, v_h: np.ndarray, anchor_p: np.ndarray,
               anchor_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class SkeletonFit:
    """p_robot = robot_origin + scale * M (p_human - human_origin)."""

    scale: float
    axes: np.ndarray
    human_origin: np.ndarray
    robot_origin: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, float).reshape(-1, 3)
        return self.robot_origin + self.scale * (p - self.human_origin) @ self.axes.T


def confident(kp: BodyKeypoints) -> dict[str, np.ndarray]:
    return {n: np.asarray(p, float) for n, p, c in zip(kp.names, kp.points, kp.confidence) if c >= MIN_CONFIDENCE}


def fit(points: Mapping[str, np.ndarray], maps: Mapping[str, DescriptorMapLike]) -> SkeletonFit | None:
    """The skeleton map for one keypoint frame: mean descriptor scale, anchors' midpoints.

    None when the profile has no descriptors or the frame lacks every anchor keypoint.
    """
    anchors = {m.descriptor.anchor: np.asarray(m.robot_anchor, float) for m in maps.values()}
    present = [a for a in anchors if a in points]
    if not present:
        return None
    m0 = next(iter(maps.values()))
    scale = float(np.mean([m.scale for m in maps.values()]))
    return SkeletonFit(scale, np.asarray(m0.axes, float), np.mean([points[a] for a in present], axis=0),
                       np.mean([anchors[a] for a in present], axis=0))


@dataclass(frozen=True)
class SkeletonView:
    names: tuple[str, ...]
    points: np.ndarray
    """(N, 3) robot-frame points of the confident keypoints."""
    segments: np.ndarray
    """(S, 2, 3) bone segments."""


def skeleton(points: Mapping[str, np.ndarray], f: SkeletonFit) -> SkeletonView:
    names = tuple(points)
    pts = f.apply(np.array([points[n] for n in names], float).reshape(-1, 3))
    index = {n: i for i, n in enumerate(names)}
    segs = [(pts[index[a]], pts[index[b]]) for a, b in BONES if a in index and b in index]
    return SkeletonView(names, pts, np.array(segs, float).reshape(-1, 2, 3))


def descriptor_targets(points: Mapping[str, np.ndarray], maps: Mapping[str, DescriptorMapLike]) -> dict[str, np.ndarray]:
    """p_r of every descriptor whose keypoint and anchor are present (retarget's own map)."""
    zero = np.zeros(3)
    out = {}
    for name, m in maps.items():
        anchor = m.descriptor.anchor
        if name in points and anchor in points:
            out[name] = m.target(points[name], zero, points[anchor], zero)[0]
    return out


@dataclass(frozen=True)
class NudgeTarget:
    descriptor: str
    base: np.ndarray | None
    """Reference position p_r in the robot frame (None when the descriptor is unknown)."""
    offset: np.ndarray
    """Δp, robot base frame."""

    @property
    def target(self) -> np.ndarray | None:
        return None if self.base is None else self.base + self.offset

    def describe(self) -> str:
        dx, dy, dz = (100.0 * self.offset).tolist()
        return f"{self.descriptor}: Δp = ({dx:+.1f}, {dy:+.1f}, {dz:+.1f}) cm"


def nudge_targets(frame: TaskFrame, maps: Mapping[str, DescriptorMapLike],
                  keypoints: BodyKeypoints | None = None) -> list[NudgeTarget]:
    """p_d = p_r + Δp for every nonzero nudge of the frame (Sec. V). p_r from the frame's
    descriptor targets (human frame), completed by the latest keypoints."""
    points = confident(keypoints) if keypoints is not None else {}
    points.update({d.name: np.asarray(d.position, float) for d in frame.descriptors})
    refs = descriptor_targets(points, maps)
    out = []
    for nudge in frame.nudges:
        offset = np.asarray(nudge.offset, float)
        if not np.any(offset):
            continue
        out.append(NudgeTarget(nudge.descriptor, refs.get(nudge.descriptor), offset))
    return out
