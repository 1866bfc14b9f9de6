"""One task frame in, one joint reference out: scaling + CCLIK + head, with the hold rules.

This is the whole retargeting pipeline without any transport, used by the service (per received
TaskFrame) and by the offline clip tool. Rules (each counted):

- a frame in another coordinate frame than ``human``, or older than ``stale_s`` -> hold;
- a frame whose ``target_ns`` is not newer than the last one -> dropped (no output);
- ``body_valid`` False -> the arms hold (no task), the head may still move; ``head_valid`` False
  -> the head holds; a descriptor whose keypoint or anchor is missing or below ``min_confidence``
  is left out of the task (its joints hold unless another task needs them);
- nudges and the speech selection on unknown descriptors are ignored;
- a non-finite step holds the last good posture (inside the CCLIK step).

Holding means publishing the last posture with zero velocity and acceleration.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kagami.protocol import TaskFrame
from kagami.robot.model import RobotModel
from kagami.robot.scaling import DescriptorMap, StackedMaps, build_maps

from .cclik import StepResult, Target
from .head import HeadLimits, head_goal, head_step
from .native import make_solver


@dataclass(frozen=True, eq=False)
class Reference:
    """Joint reference over ``names`` (profile.reference_joints), and why it was held, if it was."""

    names: tuple[str, ...]
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    held: str = ""
    result: StepResult | None = None


MIN_CONFIDENCE = 0.3
"""Descriptors below this keypoint confidence are left out of the task (default of the service's
``--min-confidence``)."""

COUNTERS = ("frames", "steps", "held_stale", "held_wrong_frame", "held_body_invalid", "dropped_out_of_order",
            "descriptors_missing", "nudges_unknown", "selection_unknown")


class Retargeter:
    """Scaling, CCLIK and head retargeting for one robot (not thread-safe)."""

    def __init__(self, robot: RobotModel, *, human_lengths: Mapping[str, float] | None = None,
                 min_confidence: float = MIN_CONFIDENCE, backend: str = "auto") -> None:
        """``backend``: the CCLIK step's, ``auto`` | ``native`` | ``python`` (:func:`~.native.make_solver`)."""
        self.robot = robot
        self.profile = robot.profile
        self.solver = make_solver(robot, backend)
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, robot.q_reference)
        frames = {f.name: data.oMf[i].translation.copy() for i, f in enumerate(robot.model.frames)}
        self.maps: dict[str, DescriptorMap] = build_maps(self.profile, frames, human_lengths)
        self._map_names = list(self.maps)
        self._anchor_of = [(name, m.descriptor.anchor) for name, m in self.maps.items()]
        self._scaling = StackedMaps.of(list(self.maps.values()))
        self.axes = np.asarray(self.profile.scaling.axes, dtype=float)
        self.min_confidence = min_confidence
        self.out_idx = robot.indices(self.profile.reference_joints)
        heads = self.profile.head_joints.joints
        self.head_limits = HeadLimits(lower={j: float(robot.lower[robot.idx_q(j)]) for j in heads},
                                      upper={j: float(robot.upper[robot.idx_q(j)]) for j in heads},
                                      velocity={j: self.profile.velocity_limits[j] for j in heads})
        self.last_target_ns: int | None = None
        self.counts = dict.fromkeys(COUNTERS, 0)

    # ------------------------------------------------------------ helpers
    def counters(self) -> dict[str, int]:
        c = self.solver.counters
        return {**self.counts, "limit_clamps": c.limit_clamps, "velocity_scaled": c.velocity_scaled,
                "collision_guard_acts": c.collision_guard_acts, "nonfinite_holds": c.nonfinite_holds}

    def hold(self, reason: str) -> Reference:
        zeros = np.zeros(len(self.out_idx))
        return Reference(self.profile.reference_joints, self.solver.q[self.out_idx].copy(), zeros, zeros.copy(), reason)

    def targets(self, frame: TaskFrame, count: bool = False) -> dict[str, Target]:
        """Robot-frame targets of the profile descriptors present (with their anchors) in ``frame``
        (:mod:`scaling`, all descriptors in one vectorized expression)."""
        descs = frame.descriptors
        index = {d.name: i for i, d in enumerate(descs)}
        rows, used = [], []
        for r, (name, anchor) in enumerate(self._anchor_of):
            i, j = index.get(name), index.get(anchor)
            if i is None or j is None or min(descs[i].confidence, descs[j].confidence) < self.min_confidence:
                self.counts["descriptors_missing"] += int(count)
                continue
            rows.append(r)
            used += (descs[i], descs[j])
        if not rows:
            return {}
        pos = np.array([d.position for d in used])
        vel = np.array([d.velocity for d in used])
        p, v = self._scaling.targets(rows, pos[0::2], vel[0::2], pos[1::2], vel[1::2])
        names = self._map_names
        return {names[r]: Target(p[k], v[k]) for k, r in enumerate(rows)}

    def _dt(self, target_ns: int) -> float:
        nominal = 1.0 / self.profile.gains.rate_hz
        if self.last_target_ns is None:
            return nominal
        dt = (target_ns - self.last_target_ns) * 1e-9
        return dt if 0.0 < dt <= 4.0 * nominal else nominal

    # ------------------------------------------------------------ the pipeline
    def process(self, frame: TaskFrame, age_s: float = 0.0) -> Reference | None:
        """Retarget one task frame (``age_s``: how old it is now). None when it is dropped."""
        self.counts["frames"] += 1
        if self.last_target_ns is not None and frame.target_ns <= self.last_target_ns:
            self.counts["dropped_out_of_order"] += 1
            return None
        if frame.frame != "human":
            self.counts["held_wrong_frame"] += 1
            return self.hold(f"task frame in {frame.frame!r}, expected 'human'")
        if age_s > self.profile.gains.stale_s:
            self.counts["held_stale"] += 1
            return self.hold(f"task frame {age_s * 1e3:.0f} ms old")
        dt = self._dt(frame.target_ns)
        self.last_target_ns = frame.target_ns

        targets = self.targets(frame, count=True) if frame.body_valid else {}
        if not frame.body_valid:
            self.counts["held_body_invalid"] += 1
        nudges = {}
        for n in frame.nudges:
            if n.descriptor in self.maps:
                nudges[n.descriptor] = self.axes @ np.asarray(n.offset)
            else:
                self.counts["nudges_unknown"] += 1
        selected = frame.selected
        if selected is not None and selected not in self.maps:
            self.counts["selection_unknown"] += 1
            selected = None
        head = None
        if frame.head_valid and self.profile.head_joints.joints:
            goal = head_goal(self.profile, self.head_limits, frame.head_pan, frame.head_tilt)
            current = {j: float(self.solver.q[self.robot.idx_q(j)]) for j in goal}
            head = head_step(current, goal, self.head_limits, dt)

        result = self.solver.step(targets, dt, nudges=nudges, selected=selected, head=head)
        self.counts["steps"] += 1
        held = "non-finite step" if result.held else ("body invalid" if not frame.body_valid else "")
        return Reference(self.profile.reference_joints, result.q[self.out_idx], result.qd[self.out_idx],
                         result.qdd[self.out_idx], held, result)
