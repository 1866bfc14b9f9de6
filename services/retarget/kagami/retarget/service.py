"""Kagami retarget service: task frames in, joint references out (CCLIK, paper Sections IV-VI).

Subscribes ``sync/frame`` (TaskFrame); for every frame publishes ``retarget/reference``
(JointReference, origin = the frame's trace), holding the last posture when the frame is invalid,
stale or in the wrong coordinate frame; publishes ``retarget/status`` (RetargetStatus: nearest
self-collision pair, active weights, safety counters) at a low rate.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from kagami.protocol import JointReference, RetargetStatus, TaskFrame
from kagami.robot import build_model, load_profile
from kagami.runtime import Node, opt, profile_opt, run_service

from .native import Backend
from .retargeter import MIN_CONFIDENCE, Reference, Retargeter


@dataclass(frozen=True)
class RetargetConfig:
    profile: str = profile_opt("robot profile: a shipped name (talos, g1, icub, romeo) or a profile .toml path")
    human_arm_length: float = opt(0.0, "operator shoulder-to-wrist length in m for the arm scaling (0: profile default)")
    min_confidence: float = opt(MIN_CONFIDENCE, "descriptors below this keypoint confidence are left out of the task")
    status_hz: float = opt(0.0, "RetargetStatus rate in Hz (0: the profile's gains.status_hz)")
    stale_ms: float = opt(0.0, "hold task frames older than this, ms (0: the profile's gains.stale_s)")
    ik_backend: Backend = opt(
        "auto", "CCLIK step: native (compiled, fails when it cannot load), python (the reference, ~2.5x slower), "
                "auto (native when it loads, else python with a warning)")


class RetargetService:
    """Wires a :class:`Retargeter` to the node: the Zenoh callback hands the newest frame to one
    worker thread, which runs one CCLIK step per frame and publishes its reference."""

    def __init__(self, node: Node, cfg: RetargetConfig) -> None:
        self.node = node
        profile = load_profile(cfg.profile)
        if cfg.stale_ms > 0:
            profile = replace(profile, gains=replace(profile.gains, stale_s=cfg.stale_ms / 1e3))
        robot = build_model(profile)
        lengths = ({name: cfg.human_arm_length for name in profile.scaling.groups}
                   if cfg.human_arm_length > 0 else None)
        self.retargeter = Retargeter(robot, human_lengths=lengths, min_confidence=cfg.min_confidence,
                                     backend=cfg.ik_backend)
        self.lock = threading.Lock()
        self.last: Reference | None = None
        self.pending: TaskFrame | None = None
        self.superseded = 0
        self.wake = threading.Condition()
        self.worker = threading.Thread(target=self._work, name="retarget", daemon=True)
        self.reference = node.publisher("retarget/reference", JointReference)
        self.status = node.publisher("retarget/status", RetargetStatus, express=False)
        node.add_counters(self.counters)
        node.subscribe("sync/frame", TaskFrame, self.on_frame)
        node.rate_loop(cfg.status_hz or profile.gains.status_hz, self.publish_status, name="status")
        self.worker.start()
        node.log.info("retarget ready", extra={"profile": profile.name, "ik_joints": len(profile.ik_joints),
                                                "pairs": len(robot.pairs),
                                                "ik_backend": self.retargeter.solver.backend})

    def counters(self) -> dict[str, int]:
        with self.lock:
            counts = self.retargeter.counters()
        counts["frames_superseded"] = self.superseded
        return counts

    def on_frame(self, frame: TaskFrame) -> None:
        """Zenoh callback: keep only the newest frame; the worker retargets it. When the worker is
        still busy, an older unprocessed frame is superseded (counted): latency beats completeness."""
        with self.wake:
            if self.pending is not None:
                self.superseded += 1
            self.pending = frame
            self.wake.notify()

    def _work(self) -> None:
        while not self.node.stop.is_set():
            with self.wake:
                while self.pending is None and not self.node.stop.is_set():
                    self.wake.wait(0.1)
                frame, self.pending = self.pending, None
            if frame is not None:
                try:
                    self.handle(frame)
                except Exception as exc:  # noqa: BLE001 - a bad frame must not kill the service
                    self.node.count_error("handler_errors", "sync/frame", exc, exc_info=True)

    def close(self) -> None:
        with self.wake:
            self.wake.notify_all()
        self.worker.join(timeout=2.0)

    def handle(self, frame: TaskFrame) -> None:
        """Retarget one frame and publish its reference (or nothing when it is dropped)."""
        age_s = max(0.0, (time.monotonic_ns() - frame.header.stamp_ns) * 1e-9)
        with self.lock:
            ref = self.retargeter.process(frame, age_s)
            if ref is None:
                return
            self.last = ref
        self.reference.put(JointReference(header=self.reference.header(origin=frame.header.trace()),
                                          names=list(ref.names), q=ref.q.tolist(), qd=ref.qd.tolist(),
                                          qdd=ref.qdd.tolist()))

    def publish_status(self, _tick: int) -> None:
        with self.lock:
            ref, counts = self.last, self.retargeter.counters()
        names: list[str] = []
        distance = None
        weights: list[float] = []
        result = ref.result if ref is not None else None
        if result is not None:
            if result.nearest is not None and result.nearest_names is not None:
                names, distance = list(result.nearest_names), float(result.nearest.distance)
            weights = np.asarray(result.weights, dtype=float).tolist()
        weight_names = list(self.retargeter.profile.ik_joints) if weights else []
        self.status.put(RetargetStatus(header=self.status.header(), nearest_pair=names, nearest_distance=distance,
                                       weight_names=weight_names, weights=weights,
                                       limit_clamps=counts["limit_clamps"],
                                       collision_guard_acts=counts["collision_guard_acts"]))


def setup(node: Node, cfg: RetargetConfig) -> RetargetService:
    return RetargetService(node, cfg)


def main(argv: list[str] | None = None) -> int:
    return run_service("retarget", RetargetConfig, setup, argv, description=__doc__ or "")


if __name__ == "__main__":
    sys.exit(main())
