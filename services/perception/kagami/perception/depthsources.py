"""Where depth frames come from (paper Section III's sensor): the simulated ToF camera, a recording,
a live Intel RealSense. No Zenoh: each source runs in a thread of whichever process owns it and
hands every frame to ``emit``; the shell (``kagami depth sim|play|realsense`` or the perception
service with ``--body depth:sim:…|rec:…|realsense``) publishes it on ``sensor/depth``.

Depth specs (the part after ``depth`` in ``--body depth…``)::

    depth                       frames from the bus (``sensor/depth``: any camera, any program)
    depth:sim:CLIP.bvh          the simulated ToF camera posed from a BVH clip (looped)
    depth:sim:synthetic[:G]     ... from the procedural demonstrator (every gesture, or gesture G)
    depth:rec:DIR               a recording (:mod:`.depthrecord`) at its own timing
    depth:realsense             a live Intel RealSense (optional extra ``kagami-perception[realsense]``)

:func:`parse_depth_spec` validates a spec; :func:`open_source` builds the source, failing early
with :class:`SourceUnavailable` (a clear one-line reason, never a traceback) when a file, a
package or a camera is missing.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from .depthframe import CameraFrame
from .pinhole import Intrinsics

DEPTH_KINDS: tuple[str, ...] = ("bus", "sim", "rec", "realsense")
SYNTHETIC = "synthetic"
Encoding = Literal["16UC1", "32FC1"]


class SourceUnavailable(ValueError):
    """A depth source cannot start (missing file, package or camera); the message says why."""


@dataclass(frozen=True)
class DepthSpec:
    """``kind`` (bus, sim, rec, realsense) and its argument (a clip, ``synthetic[:G]``, a folder)."""

    kind: str
    arg: str = ""

    def __str__(self) -> str:
        if self.kind == "bus":
            return "depth"
        return f"depth:{self.kind}:{self.arg}" if self.arg else f"depth:{self.kind}"


USAGE = "depth | depth:sim:CLIP.bvh | depth:sim:synthetic[:GESTURE] | depth:rec:DIR | depth:realsense"


def parse_depth_spec(arg: str) -> DepthSpec:
    """The argument after ``depth:`` (empty for the bus) -> :class:`DepthSpec` (ValueError otherwise)."""
    if not arg:
        return DepthSpec("bus")
    kind, _, rest = arg.partition(":")
    kind = kind.strip().lower()
    if kind in ("sim", "rec") and not rest:
        raise ValueError(f"depth source {kind} needs an argument: {USAGE}")
    if kind == "realsense" and rest:
        raise ValueError(f"depth:realsense takes no argument (got {arg!r})")
    if kind not in ("sim", "rec", "realsense"):
        raise ValueError(f"unknown depth source {arg!r}; use {USAGE}")
    return DepthSpec(kind, rest)


Emit = Callable[[CameraFrame], None]


class FrameSource(Protocol):
    name: str

    def run(self, stop: threading.Event, emit: Emit) -> None:
        """Produce frames until ``stop`` is set (or the source ends); blocks."""


def sleep_until(deadline: float, stop: threading.Event) -> bool:
    """Wait until the monotonic ``deadline``; False when ``stop`` was set meanwhile."""
    return not stop.wait(max(0.0, deadline - time.monotonic()))


class SimCamera:
    """The simulated ToF camera (:class:`~.depthsim.DepthSimulator`) at ``rate_hz``, looping a clip.

    :meth:`switch` poses the simulated person from another skeleton (a clip or the demonstrator),
    from its start: what a console request for a clip means when the body comes through this camera.
    """

    def __init__(self, skeleton: object, rate_hz: float, noise: str = "default", seed: int = 0,
                 encoding: Encoding = "16UC1", name: str = "sim") -> None:
        self.rate_hz, self.noise, self.seed, self.encoding, self.name = rate_hz, noise, seed, encoding, name
        self._lock = threading.Lock()
        self._skeleton = skeleton
        self._t0 = time.monotonic()

    def switch(self, skeleton: object, name: str) -> None:
        with self._lock:
            self._skeleton, self._t0, self.name = skeleton, time.monotonic(), name

    def _pose(self) -> tuple[dict[str, np.ndarray], float]:
        with self._lock:
            skeleton, t = self._skeleton, time.monotonic() - self._t0
        duration = getattr(skeleton, "duration", None)
        return skeleton.at(t % duration if duration else t), t  # type: ignore[attr-defined]

    def run(self, stop: threading.Event, emit: Emit) -> None:
        from .depthmsg import depth_pixels
        from .depthsim import DepthSimulator

        period = 1.0 / self.rate_hz
        with DepthSimulator(noise=self.noise, seed=self.seed) as sim:  # made on this thread (EGL)
            start = time.monotonic()
            k = 0
            while not stop.is_set():
                points, t = self._pose()
                frame = sim.frame(points, t)
                emit(CameraFrame(depth_pixels(frame.depth, self.encoding), frame.intrinsics, t, frame.keypoints_cam))
                k = max(k + 1, int((time.monotonic() - start) / period))  # behind: skip missed ticks, never burst
                if not sleep_until(start + k * period, stop):
                    return


def sim_skeleton(source: str, fps: float | None = None) -> object:
    """The simulated person of ``source``: a BVH clip (at ``fps`` when given; SourceUnavailable when it
    cannot be read), ``synthetic`` or ``synthetic:GESTURE`` (ValueError for an unknown gesture)."""
    from . import bvh
    from .humanbody import clip_skeleton, synthetic_skeleton

    if source == SYNTHETIC or source.startswith(SYNTHETIC + ":"):
        return synthetic_skeleton(source.partition(":")[2])
    try:
        return clip_skeleton(bvh.load_bvh(source, fps=fps))
    except (OSError, bvh.BVHError) as exc:
        raise SourceUnavailable(str(exc)) from None


def sim_camera(source: str, *, rate_hz: float, fps: float | None = None, noise: str = "default", seed: int = 0,
               encoding: Encoding = "16UC1") -> SimCamera:
    """The simulated camera of ``source`` (a BVH clip, ``synthetic`` or ``synthetic:GESTURE``)."""
    from .tofnoise import noise_preset

    if not rate_hz > 0:
        raise ValueError(f"the simulated camera's rate must be positive, got {rate_hz}")
    noise_preset(noise)  # ValueError naming the presets
    return SimCamera(sim_skeleton(source, fps), rate_hz, noise, seed, encoding, name=f"sim:{source}")


@dataclass(frozen=True)
class RecordedCamera:
    """A recording (:mod:`.depthrecord`) replayed at its own timing, looped or once."""

    recording: object
    loop: bool = True
    name: str = "rec"

    def run(self, stop: threading.Event, emit: Emit) -> None:
        rec = self.recording
        times = rec.times  # type: ignore[attr-defined]
        span = float(times[-1] - times[0]) + (float(np.median(np.diff(times))) if len(times) > 1 else 0.1)
        t0 = time.monotonic()
        lap = 0
        while not stop.is_set():
            for k in range(len(times)):
                offset = lap * span + float(times[k] - times[0])
                if not sleep_until(t0 + offset, stop):
                    return
                emit(CameraFrame(rec.pixels(k), rec.intrinsics, offset))  # type: ignore[attr-defined]
            if not self.loop:
                return
            lap += 1


def rec_camera(folder: str, *, loop: bool = True) -> RecordedCamera:
    from .depthrecord import Recording

    try:
        return RecordedCamera(Recording.open(folder), loop, name=f"rec:{Path(folder).name}")
    except (OSError, ValueError) as exc:
        raise SourceUnavailable(f"cannot read depth recording {folder}: {exc}") from None


REALSENSE_HINT = ("depth:realsense needs the optional package pyrealsense2 "
                  "(pip install 'kagami-perception[realsense]') and a connected Intel RealSense camera")


@dataclass(frozen=True)
class RealSenseCamera:
    """A live Intel RealSense depth stream through ``pyrealsense2`` (z16 at ``width`` x ``height``)."""

    rs: object
    width: int = 640
    height: int = 480
    fps: int = 30
    name: str = "realsense"

    def run(self, stop: threading.Event, emit: Emit) -> None:
        rs: Any = self.rs
        pipeline = rs.pipeline()
        config = rs.config()
        config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        profile = pipeline.start(config)
        try:
            scale = profile.get_device().first_depth_sensor().get_depth_scale()  # metres per unit
            k = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
            intr = Intrinsics(k.width, k.height, k.fx, k.fy, k.ppx, k.ppy)
            t0 = time.monotonic()
            while not stop.is_set():
                frames = pipeline.wait_for_frames(1000)
                raw = np.asanyarray(frames.get_depth_frame().get_data())
                pixels = raw.astype(np.uint16) if abs(scale - 1e-3) < 1e-9 else (raw * scale).astype(np.float32)
                emit(CameraFrame(pixels, intr, time.monotonic() - t0))
        finally:
            pipeline.stop()


def realsense_camera() -> RealSenseCamera:
    """A RealSense camera, checked now: the package imports and a device is connected."""
    try:
        import pyrealsense2 as rs  # type: ignore[import-not-found]
    except ImportError:
        raise SourceUnavailable(f"{REALSENSE_HINT}: the package is not installed") from None
    try:
        devices = rs.context().query_devices()
        count = len(devices)
    except Exception as exc:  # noqa: BLE001 - a driver error of any kind is "no camera"
        raise SourceUnavailable(f"{REALSENSE_HINT}: {exc}") from None
    if count == 0:
        raise SourceUnavailable(f"{REALSENSE_HINT}: no camera found")
    return RealSenseCamera(rs)


def open_source(spec: DepthSpec, *, rate_hz: float = 15.0, fps: float | None = None, noise: str = "default",
                seed: int = 0, loop: bool = True) -> FrameSource | None:
    """The source of a spec (None for ``depth``: frames come from the bus)."""
    if spec.kind == "sim":
        return sim_camera(spec.arg, rate_hz=rate_hz, fps=fps, noise=noise, seed=seed)
    if spec.kind == "rec":
        return rec_camera(spec.arg, loop=loop)
    if spec.kind == "realsense":
        return realsense_camera()
    return None
