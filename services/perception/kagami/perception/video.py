"""Frame sources for the face tracker: video files (replayed in real time), still images and cameras.

``VideoFile`` plays a file on its own clock: ``frame_at(t)`` returns the frame shown ``t`` seconds
after the start (grabbing and skipping frames to keep up, never decoding ahead), or None after
the end (``loop`` wraps instead). ``StillImage`` is a photograph (png, jpg, ...) as a one-frame
source that never ends. ``open_frames`` picks one of the two for a file. ``Camera`` grabs frames
from a webcam in a background thread so a reader always gets the newest one without blocking on
the device. All raise ValueError with a clear message when the file or device cannot be opened.
Imports cv2, not Zenoh.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np


IMAGE_SUFFIXES = frozenset({".png", ".jpg", ".jpeg", ".jpe", ".bmp", ".dib", ".tif", ".tiff", ".webp",
                            ".pbm", ".pgm", ".ppm", ".pnm", ".jp2", ".sr", ".ras", ".exr", ".hdr", ".pic"})
"""File name endings taken as still images (their content decides too: see :func:`is_still_image`)."""


def _existing_file(path: str | Path, what: str) -> Path:
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{what} {p} does not exist")
    if not p.is_file():
        raise ValueError(f"{p} is not a file")
    return p


def is_still_image(path: str | Path) -> bool:
    """True for a still image: a name ending in :data:`IMAGE_SUFFIXES`, or content an image reader
    of OpenCV recognises (a PNG named ``.avi`` is still an image)."""
    p = Path(path)
    return p.suffix.lower() in IMAGE_SUFFIXES or (p.is_file() and cv2.haveImageReader(str(p)))


def read_still(path: str | Path) -> np.ndarray:
    """A still image as a BGR frame. Raises FileNotFoundError or ValueError (not decodable)."""
    p = _existing_file(path, "image file")
    frame = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if frame is None or frame.size == 0:
        raise ValueError(f"cannot read image {p} (not an image OpenCV can decode)")
    return frame


def open_video(path: str | Path) -> tuple[cv2.VideoCapture, float, int]:
    """Open a video file: (capture, fps, frame count). Raises FileNotFoundError or ValueError."""
    p = _existing_file(path, "video file")
    cap = cv2.VideoCapture(str(p))
    ok, _ = cap.read() if cap.isOpened() else (False, None)
    if not ok:
        cap.release()
        raise ValueError(f"cannot read video {p} (not a video OpenCV can decode)")
    cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
    fps = float(cap.get(cv2.CAP_PROP_FPS))
    if not (math.isfinite(fps) and 1.0 <= fps <= 1000.0):
        fps = 30.0
    return cap, fps, int(cap.get(cv2.CAP_PROP_FRAME_COUNT))


@dataclass
class VideoFile:
    """A video file replayed in real time (``frame_at``) or read frame by frame (``frames``)."""

    path: str
    loop: bool = False

    def __post_init__(self) -> None:
        self._cap, self.fps, self.frame_count = open_video(self.path)
        self._index = -1
        self._frame: np.ndarray | None = None
        self.ended = False

    def _rewind(self) -> None:
        self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        self._index = -1

    def frame_at(self, t: float) -> np.ndarray | None:
        """The frame on screen ``t`` seconds after the start (None once a non-looping file ended)."""
        want = int(math.floor(max(t, 0.0) * self.fps + 1e-9))
        if self.loop and self.frame_count > 0:
            want %= self.frame_count
        if want < self._index:  # time went back (or the loop wrapped): restart
            self._rewind()
        while self._index < want:
            if not self._cap.grab():
                if self.loop and self._index >= 0:  # the header's frame count was wrong: learn it
                    self.frame_count = self._index + 1
                    want %= self.frame_count
                    self._rewind()
                    continue
                self.ended = True
                return None
            self._index += 1
            if self._index == want:
                ok, frame = self._cap.retrieve()
                if ok:
                    self._frame = frame
        return self._frame

    def frames(self):  # noqa: ANN201 - generator of (time, frame)
        """Every frame once, with its time (offline processing)."""
        self._rewind()
        k = 0
        while True:
            ok, frame = self._cap.read()
            if not ok:
                return
            yield k / self.fps, frame
            k += 1

    def close(self) -> None:
        self._cap.release()


@dataclass
class StillImage:
    """A photograph as a frame source: one frame (time 0), shown at every time (it never ends).

    A still is no video: OpenCV's capture opens a single image but then has no frames to replay
    (``kagami headpose photo.jpg`` used to say "has no decodable frames")."""

    path: str
    loop: bool = False  # a still never ends: looping changes nothing (accepted like VideoFile's)

    def __post_init__(self) -> None:
        self._frame = read_still(self.path)
        self.fps = 1.0
        self.frame_count = 1
        self.ended = False

    def frame_at(self, t: float) -> np.ndarray:
        """The image, whatever the time."""
        return self._frame

    def frames(self):  # noqa: ANN201 - generator of (time, frame)
        """The one frame, at time 0."""
        yield 0.0, self._frame

    def close(self) -> None:
        pass


def open_frames(path: str | Path, loop: bool = False) -> VideoFile | StillImage:
    """The frame source of a file: :class:`StillImage` for a still image, else :class:`VideoFile`.
    Raises FileNotFoundError or ValueError (unreadable) like both."""
    _existing_file(path, "video or image file")
    return StillImage(str(path), loop) if is_still_image(path) else VideoFile(str(path), loop)


class Camera:
    """A webcam read by a background thread; :meth:`latest` returns the newest frame."""

    def __init__(self, index: int | str, width: int = 640, height: int = 480, open_timeout_s: float = 5.0) -> None:
        """``index``: a device number, or any capture URL/path OpenCV opens (a stream, a file)."""
        self.index = index
        self._cap = cv2.VideoCapture(index)
        if not self._cap.isOpened():
            raise ValueError(f"cannot open camera {index} (no such device, or it is busy)")
        self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self._lock = threading.Lock()
        self._frame: np.ndarray | None = None
        self.frames_read = 0
        self.read_errors = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"camera{index}", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + open_timeout_s
        while self._frame is None and time.monotonic() < deadline:
            time.sleep(0.02)
        if self._frame is None:
            self.close()
            raise ValueError(f"camera {index} opened but gave no frame within {open_timeout_s} s")

    def _run(self) -> None:
        while not self._stop.is_set():
            ok, frame = self._cap.read()
            if not ok:
                self.read_errors += 1
                time.sleep(0.05)
                continue
            with self._lock:
                self._frame = frame
                self.frames_read += 1

    def latest(self) -> np.ndarray | None:
        with self._lock:
            return self._frame

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self._cap.release()
