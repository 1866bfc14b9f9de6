"""Motion sources of the perception service and their playback (no Zenoh, no runtime).

Source specifications (command line ``--body SPEC`` and ``--head SPEC``)::

    body:  synthetic | bvh:FILE | depth[:SPEC] | none     (depth specs: :mod:`.depthsources`)
    head:  synthetic | video:FILE | camera:INDEX | none

``parse_source`` turns a spec into a :class:`SourceSpec` (a clear ValueError otherwise). Body
sources are functions of time that return the nine descriptor positions (human frame, metres):
:class:`SyntheticBody` (the procedural demonstrator) and :class:`BvhBody` (a BVH clip, linearly
interpolated at any instant, played once or looped). :class:`BodyPlayer` is the body stream's
state: which source plays, its clock (restarted at every start), start/stop, and the sensor
model (noise, dropouts, latency). It is thread safe: the control handler and the rate loop run on
different threads.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol

import numpy as np

from . import bvh
from .depthsources import parse_depth_spec
from .sensor import Reading, SensorModel, SensorParams
from .synthetic import GESTURES, Demonstrator

BODY_KINDS: tuple[str, ...] = ("synthetic", "bvh", "depth", "none")
HEAD_KINDS: tuple[str, ...] = ("synthetic", "video", "camera", "none")
_NEEDS_ARG = {"bvh": "FILE", "video": "FILE", "camera": "INDEX"}


@dataclass(frozen=True)
class SourceSpec:
    kind: str
    arg: str = ""

    def __str__(self) -> str:
        return f"{self.kind}:{self.arg}" if self.arg else self.kind


def parse_source(text: str, role: Literal["body", "head"]) -> SourceSpec:
    """Parse ``kind`` or ``kind:ARG`` for the body or head stream."""
    kinds = BODY_KINDS if role == "body" else HEAD_KINDS
    kind, _, arg = text.strip().partition(":")
    kind = kind.strip().lower()
    usage = " | ".join(f"{k}:{_NEEDS_ARG[k]}" if k in _NEEDS_ARG else k for k in kinds)
    if kind not in kinds:
        raise ValueError(f"unknown {role} source {text!r}; use {usage}")
    if kind == "depth":
        parse_depth_spec(arg.strip())  # ValueError naming the depth specs
        return SourceSpec(kind, arg.strip())
    if kind in _NEEDS_ARG and not arg:
        raise ValueError(f"{role} source {kind} needs an argument: {kind}:{_NEEDS_ARG[kind]}")
    if kind not in _NEEDS_ARG and arg:
        raise ValueError(f"{role} source {kind} takes no argument (got {text!r})")
    if kind == "camera" and not arg.isdigit():
        raise ValueError(f"camera index must be a non-negative integer, got {arg!r}")
    return SourceSpec(kind, arg)


class BodySource(Protocol):
    name: str

    def sample(self, t: float) -> np.ndarray | None:
        """Descriptor positions (9, 3) at time ``t`` since the start; None when finished."""


@dataclass(frozen=True)
class SyntheticBody:
    demonstrator: Demonstrator
    name: str = "synthetic"

    def sample(self, t: float) -> np.ndarray | None:
        return self.demonstrator.sample(t)


@dataclass(frozen=True)
class BvhBody:
    """A clip's descriptors at its own frames, interpolated at any ``t`` (looped or once)."""

    points: np.ndarray
    frame_time: float
    loop: bool
    name: str

    @property
    def duration(self) -> float:
        return (self.points.shape[0] - 1) * self.frame_time

    def sample(self, t: float) -> np.ndarray | None:
        if t < 0:
            t = 0.0
        if t > self.duration + 1e-9:
            if not self.loop:
                return None
            t = math.fmod(t, self.duration) if self.duration > 0 else 0.0
        return bvh.interpolate(self.points, self.frame_time, np.array([t]))[0]


def synthetic_body(gesture: str = "") -> SyntheticBody:
    """The demonstrator cycling every gesture, or repeating ``gesture``."""
    if gesture and gesture not in GESTURES:
        raise ValueError(f"unknown gesture {gesture!r}; known: {', '.join(GESTURES)}")
    demo = Demonstrator(gestures=(gesture,)) if gesture else Demonstrator()
    return SyntheticBody(demo, name=f"synthetic:{gesture}" if gesture else "synthetic")


def bvh_body(path: str | Path, *, fps: float | None = None, loop: bool = True,
             anchor: Literal["first", "follow"] = "first") -> BvhBody:
    """Load a clip (FileNotFoundError / bvh.BVHError on failure) as a body source."""
    clip = bvh.load_bvh(path, fps=fps)
    pts = bvh.human_points(clip, anchor=anchor)
    stacked = np.stack([pts[n] for n in bvh.DESCRIPTORS], axis=1)
    return BvhBody(stacked, clip.frame_time, loop, name=f"bvh:{Path(path).name}")


def resolve_clip(item: str, clip_dir: str | Path | None) -> tuple[Path, float | None]:
    """A console clip request ``NAME[@FPS]`` -> (file under ``clip_dir``, fps override).

    ``NAME`` is a path relative to ``clip_dir`` (or an absolute path inside it). Only ``.bvh``
    files inside ``clip_dir`` are accepted (no ``..``, nothing outside): the request comes from
    the network.
    """
    if not clip_dir:
        raise ValueError("no clip directory configured (--clip-dir): BVH clips cannot be chosen remotely")
    name, _, fps_text = item.strip().rpartition("@") if "@" in item else (item.strip(), "", "")
    fps: float | None = None
    if fps_text:
        try:
            fps = float(fps_text)
        except ValueError:
            raise ValueError(f"bad fps in clip request {item!r} (use NAME@FPS)") from None
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive in clip request {item!r}")
    if not name or not name.endswith(".bvh"):
        raise ValueError(f"clip request {item!r} must name a .bvh file")
    rel = Path(name)
    root = Path(clip_dir).resolve()
    if ".." in rel.parts:
        raise ValueError(f"clip request {item!r} must be a path inside the clip directory {root}")
    path = (root / rel).resolve()  # an absolute ``rel`` replaces root: checked below
    if root not in path.parents:
        raise ValueError(f"clip request {item!r} must be a path inside the clip directory {root}")
    if not path.is_file():
        raise FileNotFoundError(f"clip {name!r} not found in the clip directory {root}")
    return path, fps


def list_clips(clip_dir: str | Path | None) -> list[str]:
    """Every ``.bvh`` under ``clip_dir``, as names :func:`resolve_clip` accepts."""
    if not clip_dir or not Path(clip_dir).is_dir():
        return []
    root = Path(clip_dir)
    return sorted(str(p.relative_to(root)) for p in root.rglob("*.bvh"))


class BodyPlayer:
    """Plays one body source at a time through the sensor model; start/stop from any thread."""

    def __init__(self, source: BodySource | None, sensor: SensorParams = SensorParams(),
                 running: bool = True) -> None:
        self._lock = threading.Lock()
        self._source = source
        self._sensor = SensorModel(sensor)
        self._t0: float | None = None
        self._running = running and source is not None
        self.finished = False
        self.switches = 0

    @property
    def source_name(self) -> str:
        return self._source.name if self._source is not None else "none"

    @property
    def running(self) -> bool:
        return self._running

    @property
    def started(self) -> bool:
        """True once the current source's clock runs (its first tick happened)."""
        return self._t0 is not None

    @property
    def sensor(self) -> SensorModel:
        return self._sensor

    def start(self, source: BodySource | None = None) -> None:
        """(Re)start playing ``source`` (or the current one) from its beginning."""
        with self._lock:
            if source is not None:
                self._source = source
                self.switches += 1
            self._t0 = None
            self.finished = False
            self._running = self._source is not None

    def stop(self) -> None:
        with self._lock:
            self._running = False

    def tick(self, now_s: float) -> Reading | None:
        """The sensor reading to publish at ``now_s`` (None: nothing to publish)."""
        with self._lock:
            if not self._running or self._source is None:
                return None
            if self._t0 is None:
                self._t0 = now_s
            t = self._sensor.sample_time(now_s - self._t0)
            points = self._source.sample(max(t, 0.0))
            if points is None:
                self.finished = True
                self._running = False
                return None
            return self._sensor.apply(points)
