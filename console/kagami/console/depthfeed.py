"""Depth frames and their detected keypoints, paired for the live depth view.

Handlers (Zenoh threads) put ``DepthImage`` (``sensor/depth``) and ``BodyKeypoints``
(``perception/depth/keypoints``, whose ``header.origin`` names the frame it was detected in) into
a :class:`DepthFeed`; the depth view's loop asks :meth:`DepthFeed.pick` what to draw:

* the newest frame that has its keypoints, when it is at most ``max_lag_s`` older than the newest
  frame (the detector runs behind the camera: the keypoints drawn are those of the frame shown);
* else the newest frame alone (no detector running, or it is too far behind).

The last ``keep`` frames are kept (a ring; at 30 Hz, 8 frames = 0.27 s). ``pick`` returns None
while the view has nothing new to draw, so a tick with no new frame costs nothing; ``status``
says whether a camera is seen (frames newer than ``stale_s``).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field

from kagami.protocol import BodyKeypoints, DepthImage

Key = tuple[str, int]
"""(source, seq) of a frame's header."""


@dataclass(frozen=True)
class DepthPick:
    """What to draw: a frame, its keypoints (or None), and the frame's receive time."""

    image: DepthImage
    keypoints: BodyKeypoints | None
    at: float


@dataclass
class DepthFeed:
    keep: int = 8
    max_lag_s: float = 0.5
    stale_s: float = 2.0
    lock: threading.Lock = field(default_factory=threading.Lock)
    frames: int = 0
    keypoint_sets: int = 0
    _images: OrderedDict = field(default_factory=OrderedDict)
    """Key -> (DepthImage, receive time), oldest first."""
    _keypoints: OrderedDict = field(default_factory=OrderedDict)
    """Key of the frame -> BodyKeypoints."""
    _drawn: tuple[Key, bool] | None = None

    def on_image(self, msg: DepthImage, now: float | None = None) -> None:
        t = time.monotonic() if now is None else now
        with self.lock:
            k = (msg.header.source, msg.header.seq)
            self._images.pop(k, None)
            self._images[k] = (msg, t)
            while len(self._images) > self.keep:
                old, _ = self._images.popitem(last=False)
                self._keypoints.pop(old, None)
            self.frames += 1

    def on_keypoints(self, msg: BodyKeypoints, now: float | None = None) -> None:
        o = msg.header.origin
        if o is None:
            return
        with self.lock:
            self._keypoints[(o.source, o.seq)] = msg
            while len(self._keypoints) > self.keep:
                self._keypoints.popitem(last=False)
            self.keypoint_sets += 1

    def newest_at(self) -> float | None:
        """Receive time of the newest frame (None before the first)."""
        with self.lock:
            return next(reversed(self._images.values()))[1] if self._images else None

    def seen(self, now: float) -> bool:
        """A camera is seen: the newest frame is at most ``stale_s`` old."""
        at = self.newest_at()
        return at is not None and now - at <= self.stale_s

    def pick(self, now: float | None = None) -> DepthPick | None:
        """The frame (and keypoints) to draw now, or None when it is what was drawn last / nothing."""
        t = time.monotonic() if now is None else now
        with self.lock:
            if not self._images:
                return None
            newest_key = next(reversed(self._images))
            newest_at = self._images[newest_key][1]
            if t - newest_at > self.stale_s:
                return None
            key = newest_key
            for k in reversed(self._images):
                if k in self._keypoints:
                    if newest_at - self._images[k][1] <= self.max_lag_s:
                        key = k
                    break
            kp = self._keypoints.get(key)
            token = (key, kp is not None)
            if token == self._drawn:
                return None
            self._drawn = token
            image, at = self._images[key]
            return DepthPick(image, kp, at)
