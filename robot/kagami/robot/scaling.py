"""Human -> robot scaling of motion descriptors (the reference task p_r of Eqs. 5 and Section V).

A descriptor target is its keypoint relative to an anchor keypoint (the shoulder for hands and
elbows), scaled by the limb's scale and mapped to the robot's base axes, then placed at the robot
anchor frame's position at the reference posture::

    p_r = a_robot + s * M (p_h - p_h[anchor]),      v_r = s * M (v_h - v_h[anchor])

``s`` = robot chain length / human chain length (profile ``scaling.groups``; an explicit ``scale``
overrides it). ``M`` is the profile's ``scaling.axes`` (identity for robots whose base frame is x
forward, y left, z up). Pure numpy; the robot lengths are measured once on the reduced model.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .profile import Descriptor, RobotProfile, ScalingGroup


@dataclass(frozen=True, eq=False)
class DescriptorMap:
    """Everything needed to turn one human keypoint into a robot-base target."""

    descriptor: Descriptor
    scale: float
    robot_anchor: np.ndarray
    axes: np.ndarray

    def target(self, p_h: np.ndarray, v_h: np.ndarray, anchor_p: np.ndarray, anchor_v: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """(p_r, v_r) in the robot base frame from human-frame position/velocity and the anchor's."""
        p = self.robot_anchor + self.scale * (self.axes @ (p_h - anchor_p))
        v = self.scale * (self.axes @ (v_h - anchor_v))
        return p, v


@dataclass(frozen=True, eq=False)
class StackedMaps:
    """Several :class:`DescriptorMap` as arrays, to map many descriptors in one expression."""

    scale: np.ndarray
    """n"""
    robot_anchor: np.ndarray
    """n x 3"""
    axes_t: np.ndarray
    """M^T (the maps share the profile's axes)"""
    identity: bool
    """M = I (x forward, y left, z up already): the products are skipped"""

    @staticmethod
    def of(maps: list[DescriptorMap]) -> StackedMaps:
        axes = maps[0].axes if maps else np.eye(3)
        if any(not np.array_equal(m.axes, axes) for m in maps):
            raise ValueError("descriptor maps of one profile share its scaling axes")
        scale = np.array([m.scale for m in maps], dtype=float)
        return StackedMaps(scale, np.array([m.robot_anchor for m in maps]).reshape(-1, 3), np.ascontiguousarray(axes.T),
                           bool(np.array_equal(axes, np.eye(3))))

    def targets(self, rows: list[int], p_h: np.ndarray, v_h: np.ndarray, anchor_p: np.ndarray, anchor_v: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`DescriptorMap.target` of maps ``rows`` at once (k x 3 inputs and outputs)."""
        if len(rows) == len(self.scale):  # every descriptor present (the usual frame): no gathering
            s, anchor = self.scale[:, None], self.robot_anchor
        else:
            s, anchor = self.scale[rows, None], self.robot_anchor[rows]
        dp, dv = p_h - anchor_p, v_h - anchor_v
        if not self.identity:
            dp, dv = dp @ self.axes_t, dv @ self.axes_t
        return anchor + s * dp, s * dv


def chain_length(points: Mapping[str, np.ndarray], segments: tuple[tuple[str, str], ...]) -> float:
    """Sum of segment lengths |p[b] - p[a]| over ``segments`` (names must be in ``points``)."""
    return float(sum(np.linalg.norm(np.asarray(points[b]) - np.asarray(points[a])) for a, b in segments))


def group_scale(group: ScalingGroup, robot_length: float, human_length: float | None = None) -> float:
    """Scale of a limb: the group's explicit ``scale`` if set, else robot / human chain length.

    ``human_length`` (measured, e.g. from a clip) replaces the profile's default when given.
    """
    if group.scale is not None:
        return group.scale
    h = human_length if human_length is not None else group.human_length
    if not (h > 0 and robot_length > 0):
        raise ValueError(f"scaling group {group.name!r}: lengths must be positive (robot {robot_length}, human {h})")
    return robot_length / h


def human_lengths(profile: RobotProfile, frames: list[Mapping[str, np.ndarray]]) -> dict[str, float]:
    """Median human chain length per scaling group over keypoint frames (groups with data only)."""
    out = {}
    for name, group in profile.scaling.groups.items():
        needed = {n for seg in group.human_segments for n in seg}
        values = [chain_length(f, group.human_segments) for f in frames if needed <= set(f)]
        if values:
            out[name] = float(np.median(values))
    return out


def build_maps(profile: RobotProfile, frame_positions: Mapping[str, np.ndarray],
               human: Mapping[str, float] | None = None) -> dict[str, DescriptorMap]:
    """One :class:`DescriptorMap` per profile descriptor.

    ``frame_positions``: robot frame name -> position at the reference posture (base frame).
    ``human``: measured human chain length per group (overrides the profile defaults).
    """
    human = human or {}
    axes = np.asarray(profile.scaling.axes, dtype=float)
    scales = {name: group_scale(g, chain_length(frame_positions, g.robot_segments), human.get(name))
              for name, g in profile.scaling.groups.items()}
    return {d.name: DescriptorMap(d, scales[d.scale], np.asarray(frame_positions[d.robot_anchor], dtype=float), axes)
            for d in profile.descriptors}
