"""Face detection (OpenCV Haar cascade) and single-face tracking for the head pose stream.

Paper Section VI: "the Face tracking algorithm we use translates the Face bounding box whenever
the demonstrator's head rotates along the pan and tilt axes". This module gives that bounding
box, frame after frame, for ONE person:

* Acquisition: the frontal-face Haar cascade shipped with opencv-python-headless 4.x
  (``cv2.data.haarcascades``) runs on the whole frame, downscaled to ``detect_width`` pixels
  (faces from ``min_face_px`` at that width, i.e. 48 px in a 640-pixel frame by default), in two
  size bands merged into one list (:func:`detect_faces`): OpenCV scans the pyramid levels of
  windows up to twice the cascade's 24 px at a 2-pixel stride and larger ones at 1 pixel, so the
  small band takes a fine scale step (``acquire_fine_scale_factor``) and the large band a coarse
  one (``acquire_scale_factor``). The largest face (the nearest person) is taken. With one coarse
  step for all sizes, a near operator's 71 px face (in a 640-pixel frame) could be missed while
  a 50 px face further back was found (see the perception README, "Which face is acquired").
* Tracking: later frames search only a window around the current box (``roi_margin`` box widths
  on each side) at a few scales near the current size, which is fast and keeps the same person
  when several faces are visible. A detection further than ``gate`` box widths from the current
  box is not this person and is ignored.
* Smoothing: exponential moving average of the box (weight ``smoothing`` on the new detection).
* Losses: up to ``hold_frames`` frames without a detection are bridged (still tracked, box held);
  after that the face is reported lost (``tracked`` False) while the tracker keeps looking for
  the same person near the last box; after ``lose_frames`` frames the identity is dropped and
  any face may be acquired again.

Imports cv2 (not Zenoh): a pure image-in, box-out core.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass(frozen=True)
class Box:
    """Axis-aligned face box in full-frame pixels (x right, y down)."""

    x: float
    y: float
    w: float
    h: float

    @property
    def cx(self) -> float:
        return self.x + self.w / 2.0

    @property
    def cy(self) -> float:
        return self.y + self.h / 2.0

    def scaled(self, s: float) -> Box:
        return Box(self.x * s, self.y * s, self.w * s, self.h * s)

    def shifted(self, dx: float, dy: float) -> Box:
        return Box(self.x + dx, self.y + dy, self.w, self.h)

    def blend(self, other: Box, w: float) -> Box:
        """(1 - w) * self + w * other, coordinate by coordinate."""
        a = 1.0 - w
        return Box(a * self.x + w * other.x, a * self.y + w * other.y, a * self.w + w * other.w,
                   a * self.h + w * other.h)


@dataclass(frozen=True)
class TrackerConfig:
    """Detector and tracker parameters (defaults tuned for 640x480 webcams at ~20 Hz)."""

    cascade: str = "haarcascade_frontalface_default.xml"
    detect_width: int = 320
    scale_factor: float = 1.1
    acquire_scale_factor: float = 1.2
    acquire_fine_scale_factor: float = 1.1
    min_neighbors: int = 4
    min_face_px: int = 24
    roi_margin: float = 0.8
    roi_face_px: int = 48
    gate: float = 0.6
    smoothing: float = 0.6
    hold_frames: int = 2
    lose_frames: int = 20

    def __post_init__(self) -> None:
        if not (0.0 < self.smoothing <= 1.0):
            raise ValueError(f"smoothing must be in (0, 1], got {self.smoothing}")
        if self.detect_width < 32 or self.min_face_px < 12 or self.roi_face_px < 24:
            raise ValueError("detect_width >= 32, min_face_px >= 12, roi_face_px >= 24 required")
        if not (self.scale_factor > 1.0 and self.acquire_scale_factor > 1.0 and self.acquire_fine_scale_factor > 1.0
                and self.min_neighbors >= 0):
            raise ValueError("scale factors must be > 1 and min_neighbors >= 0")
        if not (0 <= self.hold_frames <= self.lose_frames):
            raise ValueError("need 0 <= hold_frames <= lose_frames")


def load_cascade(name: str) -> cv2.CascadeClassifier:
    """The named Haar cascade from ``cv2.data.haarcascades`` (or a path to a cascade file)."""
    path = name if ("/" in name or "\\" in name) else cv2.data.haarcascades + name
    cascade = cv2.CascadeClassifier(path)
    if cascade.empty():
        raise ValueError(f"cannot load Haar cascade {name!r} (opencv-python-headless 4.x ships them)")
    return cascade


def to_gray(frame: np.ndarray) -> np.ndarray:
    """Grayscale uint8 view of a BGR, BGRA or gray frame."""
    if frame.ndim == 2:
        return frame
    if frame.ndim == 3 and frame.shape[2] == 3:
        return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    if frame.ndim == 3 and frame.shape[2] == 4:
        return cv2.cvtColor(frame, cv2.COLOR_BGRA2GRAY)
    raise ValueError(f"expected a gray, BGR or BGRA image, got shape {frame.shape}")


STRIDE_ONE_FACTOR = 2.0
"""OpenCV's cascade scans a pyramid level at a 1-pixel stride only when the window is more than this
factor times the cascade's own size (24 px for the frontal face), at a 2-pixel stride below
(``yStep = factor > 2 ? 1 : 2`` in cascadedetect.cpp)."""


def same_face(a: Box, b: Box) -> bool:
    """Two detections of one face: centres within 0.4 of the smaller width, sizes within 1.6x."""
    small, large = sorted((a.w, b.w))
    return math.hypot(a.cx - b.cx, a.cy - b.cy) < 0.4 * small and large < 1.6 * small


def merge_boxes(boxes: list[Box]) -> list[Box]:
    """One box per face, largest first: a box that is :func:`same_face` as a larger one is dropped."""
    kept: list[Box] = []
    for b in sorted(boxes, key=lambda b: -b.w * b.h):
        if not any(same_face(b, k) for k in kept):
            kept.append(b)
    return kept


def detect_faces(cascade: cv2.CascadeClassifier, gray: np.ndarray, cfg: TrackerConfig) -> list[Box]:
    """Every face in the whole frame (full-frame pixels), largest first.

    The frame is downscaled to ``detect_width`` and searched in two size bands, merged
    (:func:`merge_boxes`): windows up to :data:`STRIDE_ONE_FACTOR` times the cascade's size, which
    OpenCV scans at a 2-pixel stride, at the fine step ``acquire_fine_scale_factor`` (more levels
    make up for the coarse stride, so a face between two levels still gathers ``min_neighbors``
    overlapping hits), and larger windows (1-pixel stride) at the coarse step
    ``acquire_scale_factor``. Cost: about 1.4 times one coarse pass (README, "Which face is
    acquired").
    """
    s = min(1.0, cfg.detect_width / gray.shape[1])
    small = cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) if s < 1.0 else gray
    split = int(STRIDE_ONE_FACTOR * max(cascade.getOriginalWindowSize()))  # 48 px at detect_width
    found = list(cascade.detectMultiScale(small, cfg.acquire_scale_factor, cfg.min_neighbors,
                                          minSize=(max(split + 1, cfg.min_face_px),) * 2))
    if cfg.min_face_px <= split:
        found += list(cascade.detectMultiScale(small, cfg.acquire_fine_scale_factor, cfg.min_neighbors,
                                               minSize=(cfg.min_face_px,) * 2, maxSize=(split, split)))
    return merge_boxes([Box(float(x), float(y), float(w), float(h)).scaled(1.0 / s) for (x, y, w, h) in found])


def detect_near(cascade: cv2.CascadeClassifier, gray: np.ndarray, box: Box, cfg: TrackerConfig) -> list[Box]:
    """Faces of about ``box``'s size in a window around it (full-frame pixels)."""
    H, W = gray.shape[:2]
    m = cfg.roi_margin * max(box.w, box.h)
    x0, y0 = max(0, int(box.x - m)), max(0, int(box.y - m))
    x1, y1 = min(W, int(math.ceil(box.x + box.w + m))), min(H, int(math.ceil(box.y + box.h + m)))
    if x1 - x0 < 12 or y1 - y0 < 12:
        return []
    s = min(1.0, cfg.roi_face_px / max(box.w, 1.0))
    roi = gray[y0:y1, x0:x1]
    small = cv2.resize(roi, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) if s < 1.0 else roi
    size = box.w * s
    lo, hi = max(12, int(size / 1.4)), int(math.ceil(size * 1.4))
    if small.shape[0] < lo or small.shape[1] < lo:
        return []
    found = cascade.detectMultiScale(small, cfg.scale_factor, cfg.min_neighbors, minSize=(lo, lo), maxSize=(hi, hi))
    return [Box(float(x), float(y), float(w), float(h)).scaled(1.0 / s).shifted(x0, y0) for (x, y, w, h) in found]


def _distance(a: Box, b: Box) -> float:
    """Centre distance in units of ``a``'s width."""
    return math.hypot(a.cx - b.cx, a.cy - b.cy) / max(a.w, 1.0)


@dataclass(frozen=True)
class FaceObservation:
    """Result of one frame: the smoothed box of the tracked person (None before acquisition)."""

    box: Box | None
    tracked: bool
    detected: bool
    missed: int
    acquisitions: int


@dataclass
class FaceTracker:
    """Tracks one face across frames (see the module docstring for the policy)."""

    config: TrackerConfig = field(default_factory=TrackerConfig)

    def __post_init__(self) -> None:
        self._cascade = load_cascade(self.config.cascade)
        self.box: Box | None = None
        self.missed = 0
        self.acquisitions = 0
        self.frames = 0
        self.lost_frames = 0

    def reset(self) -> None:
        """Forget the person (the next face seen is acquired)."""
        self.box = None
        self.missed = 0

    def _match(self, candidates: list[Box]) -> Box | None:
        assert self.box is not None
        near = [c for c in candidates if _distance(self.box, c) <= self.config.gate]
        return min(near, key=lambda c: _distance(self.box, c)) if near else None  # type: ignore[arg-type]

    def update(self, frame: np.ndarray) -> FaceObservation:
        """Process one frame (BGR or gray) and return the tracked face."""
        cfg = self.config
        gray = to_gray(frame)
        self.frames += 1
        found: Box | None = None
        if self.box is None:
            faces = detect_faces(self._cascade, gray, cfg)
            if faces:
                self.box = faces[0]
                self.acquisitions += 1
                self.missed = 0
                return self._observe(True)
        else:
            found = self._match(detect_near(self._cascade, gray, self.box, cfg))
            if found is None and self.missed >= cfg.hold_frames:
                found = self._match(detect_faces(self._cascade, gray, cfg))
        if found is not None:
            assert self.box is not None
            self.box = self.box.blend(found, cfg.smoothing)
            self.missed = 0
            return self._observe(True)
        if self.box is not None:
            self.missed += 1
            if self.missed > cfg.lose_frames:
                self.box = None
        return self._observe(False)

    def _observe(self, detected: bool) -> FaceObservation:
        tracked = self.box is not None and self.missed <= self.config.hold_frames
        if not tracked:
            self.lost_frames += 1
        return FaceObservation(self.box, tracked, detected, self.missed, self.acquisitions)

