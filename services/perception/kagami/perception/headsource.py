"""Head pose sources (paper Section VI): synthetic motion, a video file or a camera.

``make_head_source(spec, ...)`` builds the source a :class:`~kagami.perception.sources.SourceSpec`
names (``video:FILE`` takes a still image too: its one frame is tracked at every tick). Each
source answers ``sample(t)`` (seconds since the stream started) with a
:class:`~kagami.perception.headpose.HeadSample`, or None when it has nothing (a video that ended,
a camera with no frame yet). No Zenoh here; cv2 is imported only for video and camera sources.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from .headpose import AngleConfig, HeadSample
from .sources import SourceSpec
from .synthetic import head_angles


class HeadSource(Protocol):
    name: str

    def sample(self, t: float) -> HeadSample | None: ...

    def close(self) -> None: ...


@dataclass
class SyntheticHead:
    name: str = "synthetic"

    def sample(self, t: float) -> HeadSample | None:
        pan, tilt = head_angles(t)
        return HeadSample(pan, tilt, True)

    def close(self) -> None:
        pass


@dataclass
class FrameHead:
    """Face tracking on frames from a :class:`VideoFile`, :class:`StillImage` or :class:`Camera`."""

    frames: object
    estimator: object
    name: str
    processed: int = 0

    def sample(self, t: float) -> HeadSample | None:
        if hasattr(self.frames, "frame_at"):
            frame = self.frames.frame_at(t)  # type: ignore[attr-defined]
        else:
            frame = self.frames.latest()  # type: ignore[attr-defined]
        if frame is None:
            return None
        self.processed += 1
        return self.estimator.update(frame)  # type: ignore[attr-defined]

    @property
    def tracker(self):  # noqa: ANN201
        return self.estimator.tracker  # type: ignore[attr-defined]

    def close(self) -> None:
        self.frames.close()  # type: ignore[attr-defined]


def make_head_source(spec: SourceSpec, *, angles: AngleConfig = AngleConfig(), tracker_config=None,  # noqa: ANN001
                     loop: bool = True) -> HeadSource | None:
    """The head source of ``spec`` (None for ``none``); FileNotFoundError/ValueError if unusable."""
    if spec.kind == "none":
        return None
    if spec.kind == "synthetic":
        return SyntheticHead()
    import cv2

    from .face import TrackerConfig
    from .headpose import HeadPoseEstimator
    from .video import Camera, open_frames

    cv2.setNumThreads(1)
    estimator = HeadPoseEstimator(angles, tracker_config or TrackerConfig())
    if spec.kind == "video":
        return FrameHead(open_frames(spec.arg, loop=loop), estimator, name=f"video:{spec.arg}")
    if spec.kind == "camera":
        return FrameHead(Camera(int(spec.arg)), estimator, name=f"camera:{spec.arg}")
    raise ValueError(f"unknown head source {spec}")
