"""Offline retargeting of a whole keypoint clip and its quality metrics.

Feeds a human-frame keypoint track (e.g. a BVH clip resampled by ``kagami.perception.bvh``) through
the same :class:`~kagami.retarget.retargeter.Retargeter` the retarget service runs, one CCLIK step
per frame, and measures:

- hand and elbow position error after scaling: |p_robot(q_k) - p_r(t_k)| per frame (mm);
- joint-limit violations: frames x joints outside [q_min, q_max] (must be 0);
- minimum self-distance over the clip (mm): every frame, the exact coal distances the guard computed
  for every pair that could be under the activation distance; every n-th frame, all pairs;
- peak joint velocity (rad/s) and the retargeting rate (frames per second of compute).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from kagami.protocol import DescriptorTarget, Header, TaskFrame
from kagami.retarget.collision import all_distances
from kagami.retarget.retargeter import Retargeter
from kagami.robot.model import RobotModel
from kagami.robot.scaling import human_lengths

HANDS = ("left_wrist", "right_wrist")
ELBOWS = ("left_elbow", "right_elbow")


@dataclass(frozen=True, eq=False)
class ClipResult:
    """Per-frame outputs (T frames) and the clip's metrics."""

    times: np.ndarray
    names: tuple[str, ...]
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    descriptor_names: tuple[str, ...]
    targets: np.ndarray
    """T x D x 3 scaled targets p_r (robot base frame; NaN where absent)."""
    positions: np.ndarray
    """T x D x 3 robot descriptor positions after each step."""
    step_s: np.ndarray
    """Wall-clock time of each frame's pipeline (s): checks, scaling, head and the CCLIK step."""
    step_cpu_s: np.ndarray
    """Thread CPU time of each frame's pipeline (s): its cost without preemption by other processes."""
    cclik_s: np.ndarray
    """Wall-clock time of the CCLIK step alone (Eqs. 1-18 and the safety guard, ``StepResult.elapsed_s``)."""
    min_distance: np.ndarray
    """T exact minimum self-distance per frame (m)."""
    limit_violations: int
    counters: dict[str, int]
    backend: str = "python"
    """The CCLIK step that ran: ``native`` or ``python``."""

    def errors(self, names: tuple[str, ...]) -> np.ndarray:
        idx = [self.descriptor_names.index(n) for n in names if n in self.descriptor_names]
        err = np.linalg.norm(self.positions[:, idx] - self.targets[:, idx], axis=2).ravel()
        return err[np.isfinite(err)]

    def metrics(self) -> dict[str, float]:
        hand, elbow = self.errors(HANDS) * 1e3, self.errors(ELBOWS) * 1e3

        def pct(a: np.ndarray, p: float) -> float:
            return float(np.percentile(a, p)) if len(a) else float("nan")
        return {
            "frames": float(len(self.times)),
            "hand_err_mm_p50": pct(hand, 50), "hand_err_mm_p95": pct(hand, 95),
            "elbow_err_mm_p50": pct(elbow, 50), "elbow_err_mm_p95": pct(elbow, 95),
            "limit_violations": float(self.limit_violations),
            "min_self_dist_mm": float(np.min(self.min_distance) * 1e3) if len(self.min_distance) else float("nan"),
            "peak_qd": float(np.max(np.abs(self.qd))) if len(self.qd) else 0.0,
            "step_ms_p50": float(np.median(self.step_s) * 1e3), "step_ms_p99": float(np.percentile(self.step_s, 99) * 1e3),
            "step_cpu_ms_p50": float(np.median(self.step_cpu_s) * 1e3),
            "cclik_ms_p50": float(np.median(self.cclik_s) * 1e3) if len(self.cclik_s) else float("nan"),
            "cclik_ms_p99": float(np.percentile(self.cclik_s, 99) * 1e3) if len(self.cclik_s) else float("nan"),
            "frames_per_s": float(len(self.step_s) / max(np.sum(self.step_s), 1e-12)),
            "guard_acts": float(self.counters.get("collision_guard_acts", 0)),
            "limit_clamps": float(self.counters.get("limit_clamps", 0)),
        }


def task_frames(names: tuple[str, ...], points: np.ndarray, rate: float, start: int = 0) -> list[TaskFrame]:
    """TaskFrames from a keypoint track (T x K x 3, human frame) with finite-difference velocities;
    ``start`` numbers the first frame (target time start / rate)."""
    vel = np.gradient(points, 1.0 / rate, axis=0) if len(points) > 1 else np.zeros_like(points)
    frames = []
    for k in range(len(points)):
        t_ns = int(round((k + start) * 1e9 / rate)) + 1
        descs = [DescriptorTarget(name=n, position=points[k, i].tolist(), velocity=vel[k, i].tolist())
                 for i, n in enumerate(names)]
        frames.append(TaskFrame(header=Header(source="clip", seq=k, stamp_ns=t_ns, wall_ns=t_ns), target_ns=t_ns,
                                body_valid=True, head_valid=False, descriptors=descs))
    return frames


def retarget_track(robot: RobotModel, names: tuple[str, ...], points: np.ndarray, rate: float, *,
                   measure_human: bool = True, distance_every: int = 1, settle_s: float = 2.0,
                   backend: str = "auto") -> ClipResult:
    """Retarget a keypoint track (T x K x 3 at ``rate`` Hz); see the module doc for the metrics.

    ``settle_s``: before the clip, hold its first frame this long (not measured), so the robot
    starts on the clip's first pose instead of catching up from its reference posture.
    ``measure_human``: scale with the clip's own median limb lengths instead of the profile's.
    ``distance_every``: independent exact all-pair distances every n-th frame (1 = every frame);
    the other frames use the guard's exact distances of the pairs near enough to matter.
    ``backend``: the CCLIK step's (``auto`` | ``native`` | ``python``).
    """
    profile = robot.profile
    lengths = None
    if measure_human:
        lengths = human_lengths(profile, [dict(zip(names, p)) for p in points])
    rt = Retargeter(robot, human_lengths=lengths, backend=backend)
    desc_names = tuple(d.name for d in profile.descriptors)
    out_idx = rt.out_idx
    T, D = len(points), len(desc_names)
    q = np.zeros((T, len(out_idx)))
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    targets = np.full((T, D, 3), np.nan)
    positions = np.zeros((T, D, 3))
    step_s = np.zeros(T)
    step_cpu = np.zeros(T)
    cclik = np.full(T, np.nan)
    min_d = []
    violations = 0
    lo, hi = robot.lower, robot.upper
    n_settle = int(round(settle_s * rate))
    if n_settle and T:
        for frame in task_frames(names, np.repeat(points[:1], n_settle, axis=0), rate):
            rt.process(frame)
    for k, frame in enumerate(task_frames(names, points, rate, start=n_settle)):
        t0, c0 = time.perf_counter(), time.thread_time()
        ref = rt.process(frame)
        step_s[k], step_cpu[k] = time.perf_counter() - t0, time.thread_time() - c0
        if ref is not None and ref.result is not None:
            cclik[k] = ref.result.elapsed_s
        assert ref is not None
        q[k], qd[k], qdd[k] = ref.q, ref.qd, ref.qdd
        full = rt.solver.q
        violations += int(np.count_nonzero((full < lo - 1e-12) | (full > hi + 1e-12)))
        for i, (name, tgt) in enumerate(rt.targets(frame).items()):
            targets[k, desc_names.index(name)] = tgt.position
        pos = rt.solver.positions()
        positions[k] = [pos[n] for n in desc_names]
        if profile.collision.enabled and robot.pairs:
            # the guard's exact distances at this posture cover every pair that could be under the
            # activation distance; every n-th frame all pairs are checked independently as well
            after = ref.result.min_distance_after if ref.result is not None else None
            d = after if after is not None else profile.collision.activation_distance
            if k % distance_every == 0:
                d = min(d, float(all_distances(robot, full).min()))
            min_d.append(d)
    return ClipResult(times=np.arange(T) / rate, names=profile.reference_joints, q=q, qd=qd, qdd=qdd,
                      descriptor_names=desc_names, targets=targets, positions=positions, step_s=step_s,
                      step_cpu_s=step_cpu, cclik_s=cclik[np.isfinite(cclik)],
                      min_distance=np.array(min_d), limit_violations=violations, counters=rt.counters(),
                      backend=rt.solver.backend)
