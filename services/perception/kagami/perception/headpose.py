"""Head pan/tilt from the face box displacement (paper Section VI).

The paper assumes the demonstrator stands on one spot, so the face box moves only when the head
rotates; the incremental translations u, v of the box give

    θ_p = atan(u),    θ_t = atan(v)                                  (Section VI)

Here u and v are the displacement of the smoothed box centre from its *reference* (the centre
when the face was first acquired: the operator is assumed to look straight at the start),
normalised by the camera focal length f in pixels:

    u = pan_sign * (c_x - c_x,ref) / f,    v = tilt_sign * (c_y,ref - c_y) / f

Image x runs right and y down, so with the default signs (+1, +1) a face moving to the image's
right gives pan > 0 and a face moving up gives tilt > 0. For a camera facing the operator (not
mirrored) the operator's left is the image's right, which matches the protocol (``HeadPose``:
pan > 0 turns to the operator's left, tilt > 0 looks up). Use ``pan_sign = -1`` for a mirrored
(selfie-view) camera. ``focal_px`` defaults to the frame width (a 53° horizontal field of view,
typical of webcams). The reference is kept across short and long losses (same spot); call
:meth:`HeadPoseEstimator.reset` to take a new one.

While the face is lost the angles repeat the last tracked value with ``tracked`` False
(protocol rule: they must not drive motion); before the first acquisition they are 0, untracked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .face import Box, FaceTracker, TrackerConfig


@dataclass(frozen=True)
class AngleConfig:
    """How box displacements become angles; each is also a perception service option of the same
    name and help (``--focal-px``, ``KAGAMI_PERCEPTION_FOCAL_PX``): the service config nests this one."""

    focal_px: float | None = field(default=None, metadata={
        "help": "face tracker focal length in pixels (default: the frame width)"})
    pan_sign: float = field(default=1.0, metadata={
        "help": "+1: face moving to the image right is pan > 0 (camera facing the operator); "
                "-1 for a mirrored camera"})
    tilt_sign: float = field(default=1.0, metadata={
        "help": "+1: face moving up in the image is tilt > 0"})

    def __post_init__(self) -> None:
        if self.focal_px is not None and not (math.isfinite(self.focal_px) and self.focal_px > 0):
            raise ValueError(f"focal_px must be a positive number, got {self.focal_px!r}")
        if self.pan_sign not in (1.0, -1.0) or self.tilt_sign not in (1.0, -1.0):
            raise ValueError("pan_sign and tilt_sign must be +1 or -1")


def pan_tilt(box: Box, ref: Box, focal_px: float, cfg: AngleConfig = AngleConfig()) -> tuple[float, float]:
    """(θ_p, θ_t) = (atan(u), atan(v)) of Section VI for a box displaced from ``ref``."""
    u = cfg.pan_sign * (box.cx - ref.cx) / focal_px
    v = cfg.tilt_sign * (ref.cy - box.cy) / focal_px
    return math.atan(u), math.atan(v)


@dataclass(frozen=True)
class HeadSample:
    pan: float
    tilt: float
    tracked: bool
    box: Box | None = None


@dataclass
class HeadPoseEstimator:
    """Frames in, :class:`HeadSample` out: face tracker plus the Section VI angle mapping."""

    angles: AngleConfig = field(default_factory=AngleConfig)
    tracker_config: TrackerConfig = field(default_factory=TrackerConfig)

    def __post_init__(self) -> None:
        self.tracker = FaceTracker(self.tracker_config)
        self.ref: Box | None = None
        self.pan = 0.0
        self.tilt = 0.0

    def reset(self) -> None:
        """Take a new reference at the next acquisition (and forget the person)."""
        self.tracker.reset()
        self.ref = None
        self.pan = self.tilt = 0.0

    def update(self, frame: np.ndarray) -> HeadSample:
        obs = self.tracker.update(frame)
        if obs.tracked and obs.box is not None:
            if self.ref is None:
                self.ref = obs.box
            f = self.angles.focal_px or float(frame.shape[1])
            self.pan, self.tilt = pan_tilt(obs.box, self.ref, f, self.angles)
            return HeadSample(self.pan, self.tilt, True, obs.box)
        return HeadSample(self.pan, self.tilt, False, obs.box)
