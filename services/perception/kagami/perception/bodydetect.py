"""The Section III body detector: one depth frame in, the nine descriptor keypoints out.

Paper Section III (and its ref. [19]): a model-based feature detector on a time-of-flight depth
image, no training data. :func:`detect_body` chains the pure steps

1. :func:`~.segment.segment_person` — range gate, floor plane, the demonstrator's component;
2. :func:`~.torso.fit_torso` — torso and head blobs: head, neck, shoulders, waist;
3. :func:`~.extremities.find_arms` — skeleton endpoints and closest-to-camera hands, elbows
   on the arm's path;
4. left/right: the camera faces the person, so **the person's left is on the image right**
   (larger ``u``, larger optical-frame ``x``); ``mirrored=True`` is for a mirrored image.

Result: :class:`BodyDetection` — the nine keypoints (``HUMAN_KEYPOINTS`` order) in the camera's
optical frame (x right, y down, z forward, metres), a confidence per point, and a ``reason``.
A keypoint not found has confidence 0 and NaN coordinates: no position is made up. Bad input
(wrong shape, empty, all zero, NaN pixels — NaN counts as no return —, nobody in view) gives a
detection with all confidences 0 and a reason, never an exception. Pure functions; the tracker
over time is :mod:`.bodytrack`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from kagami.protocol import HUMAN_KEYPOINTS

from .crop import crop_to
from .extremities import Arm, ArmConfig, find_arms
from .pinhole import Intrinsics
from .segment import SegmentConfig, segment_person
from .torso import Torso, TorsoConfig, fit_torso

INDEX = {name: k for k, name in enumerate(HUMAN_KEYPOINTS)}


@dataclass(frozen=True)
class DetectorConfig:
    """Everything :func:`detect_body` needs besides the frame."""

    segment: SegmentConfig = field(default_factory=SegmentConfig)
    torso: TorsoConfig = field(default_factory=TorsoConfig)
    arms: ArmConfig = field(default_factory=ArmConfig)
    mirrored: bool = False
    """True when the image is mirrored (the person's left on the image left)."""
    crop_margin_px: int = 16
    """The steps after segmentation run on the silhouette's bounding box grown by this (more than
    the torso opening's radius, about 8 px for a person at 2.4 m in a 320x240 frame)."""


@dataclass(frozen=True)
class BodyDetection:
    """Nine keypoints (``names``) in the optical frame, (9, 3) metres, NaN where not found;
    ``confidence`` (9,) in [0, 1] (0 = not found); ``reason`` is "" for a person found, else why
    not; ``hand_source`` says what found each hand (left, right: ``skeleton``, ``closest`` or "")."""

    points: np.ndarray
    confidence: np.ndarray
    reason: str = ""
    hand_source: tuple[str, str] = ("", "")
    names: tuple[str, ...] = HUMAN_KEYPOINTS
    silhouette: np.ndarray | None = field(default=None, repr=False, compare=False)
    """(H, W) bool: the demonstrator's pixels in the frame (None when nobody was found); what a
    :class:`~.background.BackgroundModel` must not learn."""

    @property
    def found(self) -> np.ndarray:
        """(9,) bool: which keypoints were found."""
        return self.confidence > 0

    def point(self, name: str) -> np.ndarray | None:
        """One keypoint (3,), or None when not found."""
        k = INDEX[name]
        return self.points[k] if self.confidence[k] > 0 else None

    @property
    def both_hands(self) -> bool:
        return bool(self.confidence[INDEX["left_wrist"]] > 0 and self.confidence[INDEX["right_wrist"]] > 0)


def nothing(reason: str) -> BodyDetection:
    """A detection with no keypoints and why."""
    return BodyDetection(np.full((len(HUMAN_KEYPOINTS), 3), np.nan), np.zeros(len(HUMAN_KEYPOINTS)), reason)


def assemble(torso: Torso, arms: tuple[Arm, Arm], mirrored: bool) -> BodyDetection:
    """Name the image-left/right parts as the person's sides and stack the nine keypoints."""
    right, left = (1, 0) if mirrored else (0, 1)  # image index of the person's right and left
    pts = np.full((len(HUMAN_KEYPOINTS), 3), np.nan)
    conf = np.zeros(len(HUMAN_KEYPOINTS))

    def put(name: str, p: np.ndarray | None, c: float) -> None:
        if p is not None and c > 0 and np.all(np.isfinite(p)):
            pts[INDEX[name]] = p
            conf[INDEX[name]] = c

    put("head", torso.head, torso.head_conf)
    put("neck", torso.neck, torso.neck_conf)
    put("waist", torso.waist, torso.waist_conf)
    for side, k in (("left", left), ("right", right)):
        put(f"{side}_shoulder", torso.shoulders[k], torso.shoulder_conf[k])
        put(f"{side}_elbow", arms[k].elbow, arms[k].elbow_conf)
        put(f"{side}_wrist", arms[k].wrist, arms[k].wrist_conf)
    return BodyDetection(pts, conf, "", (arms[left].source, arms[right].source))


def detect_body(depth: np.ndarray, intr: Intrinsics, cfg: DetectorConfig = DetectorConfig(),
                background: np.ndarray | None = None) -> BodyDetection:
    """The nine keypoints of the demonstrator in one z-depth image (metres, 0 = no return);
    ``background``: the empty scene's depth (:class:`~.background.BackgroundModel`), or None."""
    try:
        d = np.asarray(depth, dtype=np.float32)
    except (TypeError, ValueError) as exc:
        return nothing(f"depth image is not numeric ({exc})")
    seg = segment_person(d, intr, cfg.segment, background)
    if not seg.found:
        return nothing(seg.reason)
    box = crop_to(seg.mask, intr, cfg.crop_margin_px)
    mask, depth, intr = box.take(seg.mask), box.take(seg.depth), box.intrinsics
    torso = fit_torso(mask, depth, seg.median_m, intr, cfg.torso)
    if torso is None:
        return nothing("no torso in the silhouette (too thin for a person)")
    return replace(assemble(torso, find_arms(mask, depth, intr, torso, cfg.arms), cfg.mirrored), silhouette=seg.mask)
