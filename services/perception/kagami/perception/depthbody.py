"""The depth body stream: depth frames in, body keypoints out (paper Section III), no Zenoh.

What the perception service runs with ``--body depth…``:

1. :class:`LatestFrame` — a one-slot mailbox between the bus callback (or a built-in camera's
   thread) and the detector's own loop: **the newest frame wins**; a frame replaced before the
   detector took it is counted (``depth_frames_dropped``).
2. :class:`DepthBodyStream` — per frame taken: ordering (a frame of the same camera with a lower
   ``seq`` and an older wall stamp is ``out_of_order``; a lower ``seq`` with a newer stamp is a
   camera restart and resets the tracker), age (older than ``depth_max_age_s`` by the wall clock:
   ``stale``), then :func:`~.bodydetect.detect_body` (with the scene's
   :class:`~.background.BackgroundModel` when ``depth_background_frames`` > 0: fed every frame
   with the person's silhouette — while it learns, only a silhouette with both hands found, since
   a chair in the empty room passes the plain rule's torso test — and reset with the tracker on a
   camera restart), the reach gate (:func:`reach_gate`: a
   wrist or elbow farther from its shoulder than an arm reaches is not found) and
   :class:`~.bodytrack.BodyTracker`, then the camera → human frame transform of :class:`DepthMount`.
3. **Missing keypoints**: a keypoint not found in a frame where the person is found repeats its
   last detected position with confidence 0 (the sensor model's convention; retarget leaves
   descriptors below ``--min-confidence`` out of the task and sync carries the confidence); a
   keypoint not found since the person was (re)acquired is left out of the message (no position
   is made up). A frame in which nobody is found (empty, all zero, nobody in view, a person who
   walked out) gives no keypoints at all: the stream falls silent, so sync's body timeout makes
   retarget hold the posture, exactly as for a silent stream; and the held positions are
   forgotten (a person coming back starts fresh).

The human frame (protocol ``BodyKeypoints``): z up, x forward out of the person's chest, y to
their left, origin on the floor between the feet — the frame of the BVH and synthetic sources,
and the simulated room's world frame. :class:`DepthMount` places the camera in it: at
(``x``, ``y``, ``z``) looking back along -x (toward a person facing it), tilted down by ``pitch``:
``p_human = Rᵀ (p_cam − t)`` with :meth:`~.pinhole.CameraPose.looking_along_minus_x` (the
simulated camera's own pose, 2.5 m in front at 1.2 m, by default).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from kagami.protocol import HUMAN_KEYPOINTS, DepthImage

from .background import BackgroundConfig, BackgroundModel
from .bodydetect import INDEX, BodyDetection, DetectorConfig, detect_body
from .bodytrack import BodyTracker
from .pinhole import CameraPose, Intrinsics

NO_RETURNS = "no depth returns"
"""Start of the detector's reason for an empty or all-zero frame (``depth_empty_frames``)."""


@dataclass(frozen=True)
class DepthMount:
    """The depth body stream's settings; each is a perception service option of the same name."""

    depth_camera_x_m: float = field(default=2.5, metadata={
        "help": "depth camera position in the human frame: metres in front of the person (x)"})
    depth_camera_y_m: float = field(default=0.0, metadata={
        "help": "depth camera position in the human frame: metres to the person's left (y)"})
    depth_camera_z_m: float = field(default=1.2, metadata={
        "help": "depth camera position in the human frame: height above the floor, metres (z)"})
    depth_camera_pitch_deg: float = field(default=0.0, metadata={
        "help": "depth camera downward tilt, degrees (it looks back along -x at the person)"})
    depth_mirrored: bool = field(default=False, metadata={
        "help": "the depth image is mirrored (the person's left on the image left)"})
    depth_max_age_s: float = field(default=1.0, metadata={
        "help": "depth frames older than this (wall clock) are dropped as stale (0: never)"})
    depth_wrist_reach_m: float = field(default=0.8, metadata={
        "help": "a wrist detected farther than this from its shoulder is implausible: not found (0: no check)"})
    depth_elbow_reach_m: float = field(default=0.5, metadata={
        "help": "an elbow detected farther than this from its shoulder is implausible: not found (0: no check)"})
    depth_sim_rate_hz: float = field(default=15.0, metadata={
        "help": "frame rate of the built-in simulated camera (depth:sim:...)"})
    depth_noise: str = field(default="default", metadata={
        "help": "ToF noise of the built-in simulated camera: default | none"})
    depth_background_frames: int = field(default=0, metadata={
        "help": "learn a background model of the static scene from this many first frames (the person "
                "masked out) and drop whatever is no nearer than it, e.g. a chair beside the person "
                "(0: off; a fixed camera only)"})

    def __post_init__(self) -> None:
        vals = (self.depth_camera_x_m, self.depth_camera_y_m, self.depth_camera_z_m, self.depth_camera_pitch_deg)
        if not np.all(np.isfinite(vals)):
            raise ValueError("the depth camera's position and pitch must be finite")
        if not -89.0 <= self.depth_camera_pitch_deg <= 89.0:
            raise ValueError(f"--depth-camera-pitch-deg must be within -89..89, got {self.depth_camera_pitch_deg}")
        if min(self.depth_wrist_reach_m, self.depth_elbow_reach_m) < 0:
            raise ValueError("--depth-wrist-reach-m and --depth-elbow-reach-m must not be negative")
        if self.depth_background_frames < 0:
            raise ValueError(f"--depth-background-frames must not be negative, got {self.depth_background_frames}")
        if self.depth_max_age_s < 0 or not self.depth_sim_rate_hz > 0:
            raise ValueError("--depth-max-age-s must not be negative and --depth-sim-rate-hz must be positive")

    @property
    def pose(self) -> CameraPose:
        """Human frame -> the camera's optical frame."""
        position = np.array([self.depth_camera_x_m, self.depth_camera_y_m, self.depth_camera_z_m])
        return CameraPose.looking_along_minus_x(position, self.depth_camera_pitch_deg)


class LatestFrame:
    """A one-frame mailbox, thread safe: :meth:`put` replaces (and counts) an untaken frame."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._frame: DepthImage | None = None
        self.received = 0
        self.dropped = 0

    def put(self, frame: DepthImage) -> None:
        with self._lock:
            self.received += 1
            if self._frame is not None:
                self.dropped += 1
            self._frame = frame

    def take(self) -> DepthImage | None:
        with self._lock:
            frame, self._frame = self._frame, None
            return frame


_ARM = {side: tuple(INDEX[f"{side}_{part}"] for part in ("shoulder", "elbow", "wrist")) for side in ("left", "right")}


def reach_gate(det: BodyDetection, wrist_m: float, elbow_m: float) -> tuple[BodyDetection, int]:
    """The detection with each wrist (elbow) found farther than ``wrist_m`` (``elbow_m``) from its
    shoulder marked not found (confidence 0, NaN), and how many were: a human arm reaches about
    0.56 m (upper arm 0.30 + forearm 0.26 m for a 0.38 m shoulder span), so such a point is
    another extremity (a foot, an arm stub's end) taken for the hand. 0 disables a bound; a
    keypoint whose shoulder was not found is kept."""
    points, conf = det.points.copy(), det.confidence.copy()
    cut = 0
    for shoulder, elbow, wrist in _ARM.values():
        if conf[shoulder] <= 0:
            continue
        for k, reach in ((elbow, elbow_m), (wrist, wrist_m)):
            if reach > 0 and conf[k] > 0 and np.linalg.norm(points[k] - points[shoulder]) > reach:
                points[k], conf[k] = np.nan, 0.0
                cut += 1
    return (replace(det, points=points, confidence=conf) if cut else det), cut


def image_depth(msg: DepthImage) -> tuple[np.ndarray, Intrinsics]:
    """The frame as float32 z-depth metres (0 = no return; NaN pixels become 0) and its intrinsics."""
    raw = np.asarray(msg.to_array())
    depth = raw.astype(np.float32) / 1000.0 if msg.encoding == "16UC1" else np.nan_to_num(raw, nan=0.0)
    return depth, Intrinsics(msg.width, msg.height, msg.fx, msg.fy, msg.cx, msg.cy)


@dataclass(frozen=True)
class BodyFrame:
    """Keypoints of one depth frame: ``names`` (a subset of the nine, in their order), positions in
    the camera's optical frame and in the human frame (N, 3), confidence (N,)."""

    names: tuple[str, ...]
    camera: np.ndarray
    human: np.ndarray
    confidence: np.ndarray


COUNTERS = ("depth_frames", "depth_frames_detected", "depth_out_of_order",
            "depth_stale", "depth_empty_frames", "depth_no_person", "depth_camera_restarts",
            "depth_keypoints_missing", "depth_keypoints_implausible")


class DepthBodyStream:
    """Depth frames -> body keypoints in both frames (module doc). Call from one thread."""

    def __init__(self, mount: DepthMount = DepthMount(), detector: DetectorConfig | None = None,
                 detect: Callable[[np.ndarray, Intrinsics, DetectorConfig], BodyDetection] = detect_body) -> None:
        """``detect``: the frame detector (:func:`~.bodydetect.detect_body`; tests pass crafted detections;
        with a background model it is called with ``background=``)."""
        self.detect = detect
        self.mount = mount
        self.pose = mount.pose
        self.detector = detector or DetectorConfig(mirrored=mount.depth_mirrored)
        self.tracker = BodyTracker()
        self.background = self._new_background()
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.reason = "waiting for depth frames"
        self._held = np.full((len(HUMAN_KEYPOINTS), 3), np.nan)
        self._last: tuple[str, int, int] | None = None  # source, seq, wall_ns

    def _order(self, msg: DepthImage) -> str:
        h = msg.header
        last = self._last
        if last is not None and h.source == last[0] and h.seq <= last[1]:
            if h.wall_ns <= last[2]:
                return "out_of_order"
            self.counts["depth_camera_restarts"] += 1
            self.tracker = BodyTracker()
            self.background = self._new_background()
            self._forget()
        self._last = (h.source, h.seq, h.wall_ns)
        return ""

    def _new_background(self) -> BackgroundModel | None:
        n = self.mount.depth_background_frames
        return BackgroundModel(BackgroundConfig(learn_frames=n)) if n > 0 else None

    def _detect(self, depth: np.ndarray, intr: Intrinsics) -> BodyDetection:
        model = self.background
        if model is None:
            return self.detect(depth, intr, self.detector)
        det = self.detect(depth, intr, self.detector, background=model.background)
        if det.reason.startswith("background model"):  # the camera's image size changed: learn again
            model.update(depth)
            return self.detect(depth, intr, self.detector)
        # While learning, only a silhouette with both hands found is a person to keep out of the
        # background: furniture in the empty room passes the plain rule's torso test, but has no hands.
        model.update(depth, det.silhouette if model.ready or det.both_hands else None)
        return det

    def _forget(self) -> None:
        self._held[:] = np.nan

    def _lost(self, counter: str, reason: str) -> None:
        self.counts[counter] += 1
        self.reason = reason
        self._forget()

    def process(self, msg: DepthImage, now_wall_ns: int) -> BodyFrame | None:
        """The keypoints of ``msg``, or None (counted, :attr:`reason` says why) when none are published."""
        self.counts["depth_frames"] += 1
        if self._order(msg):
            self.counts["depth_out_of_order"] += 1
            self.reason = f"out-of-order depth frame (seq {msg.header.seq})"
            return None
        age = (now_wall_ns - msg.header.wall_ns) / 1e9
        if self.mount.depth_max_age_s > 0 and age > self.mount.depth_max_age_s:
            self.counts["depth_stale"] += 1
            self.reason = f"stale depth frame ({age:.2f} s old)"
            return None
        depth, intr = image_depth(msg)
        det, cut = reach_gate(self._detect(depth, intr), self.mount.depth_wrist_reach_m,
                              self.mount.depth_elbow_reach_m)
        self.counts["depth_keypoints_implausible"] += cut
        det = self.tracker.update(det, msg.header.stamp_ns / 1e9)
        if det.reason.startswith(NO_RETURNS):
            self._lost("depth_empty_frames", det.reason)
            return None
        if det.reason or not det.found.any():
            self._lost("depth_no_person", det.reason or "nobody in view")
            return None
        found = det.found
        self._held[found] = det.points[found]
        self.counts["depth_keypoints_missing"] += int(np.count_nonzero(~found))
        keep = np.all(np.isfinite(self._held), axis=1)
        cam = self._held[keep].copy()
        self.counts["depth_frames_detected"] += 1
        self.reason = ""
        return BodyFrame(tuple(n for n, k in zip(HUMAN_KEYPOINTS, keep) if k), cam, self.pose.to_world(cam),
                         np.where(found, det.confidence, 0.0)[keep])
