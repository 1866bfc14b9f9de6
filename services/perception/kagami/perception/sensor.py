"""Sensor model: make a clean keypoint source look like a real depth-camera tracker.

Paper Section III's keypoints come from a time-of-flight camera at about 14 Hz: noisy, sometimes
missing, and late. This model adds, independently and reproducibly (seeded):

* ``noise_m``: zero-mean Gaussian noise, standard deviation in metres, per coordinate;
* ``dropout``: probability that a whole frame is lost (nothing is published);
* ``point_dropout``: probability that one point is missing in a published frame; it then
  repeats its last reported position with confidence 0 (consumers must not track it);
* ``latency_s``: the frame published at time t shows the person at ``t - latency_s``
  (:meth:`SensorModel.sample_time`).

With every parameter at 0 the model is the identity (confidence 1 everywhere). Pure numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class SensorParams:
    """The sensor model's parameters; each is also a perception service option of the same name and
    help (``--noise-m``, ``KAGAMI_PERCEPTION_NOISE_M``): the service config nests this one."""

    noise_m: float = field(default=0.0, metadata={
        "help": "sensor model: Gaussian keypoint noise, standard deviation in metres"})
    dropout: float = field(default=0.0, metadata={
        "help": "sensor model: probability that a body frame is lost"})
    point_dropout: float = field(default=0.0, metadata={
        "help": "sensor model: probability that one keypoint is missing (confidence 0)"})
    latency_s: float = field(default=0.0, metadata={
        "help": "sensor model: body frames show the person this many seconds ago"})
    seed: int = field(default=0, metadata={
        "help": "sensor model random seed"})

    def __post_init__(self) -> None:
        for name in ("noise_m", "latency_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"sensor {name} must be a finite number >= 0, got {v!r}")
        for name in ("dropout", "point_dropout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 <= v <= 1):
                raise ValueError(f"sensor {name} must be a probability in [0, 1], got {v!r}")


@dataclass(frozen=True)
class Reading:
    """One sensor frame: positions (N, 3) and per-point confidence (N,)."""

    points: np.ndarray
    confidence: np.ndarray


@dataclass
class SensorModel:
    """Stateful (random generator, last positions) application of :class:`SensorParams`."""

    params: SensorParams = field(default_factory=SensorParams)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.params.seed)
        self._last: np.ndarray | None = None
        self.frames_dropped = 0
        self.points_dropped = 0

    def sample_time(self, t: float) -> float:
        """The instant of the person a frame published at ``t`` shows."""
        return t - self.params.latency_s

    def apply(self, points: np.ndarray) -> Reading | None:
        """The sensor's view of the true ``points`` (N, 3); None when the frame is dropped."""
        p = self.params
        pts = np.array(points, dtype=float, copy=True)
        if p.dropout > 0 and self._rng.random() < p.dropout:
            self.frames_dropped += 1
            return None
        if p.noise_m > 0:
            pts = pts + self._rng.normal(0.0, p.noise_m, size=pts.shape)
        conf = np.ones(pts.shape[0])
        if p.point_dropout > 0:
            lost = self._rng.random(pts.shape[0]) < p.point_dropout
            if lost.any():
                self.points_dropped += int(lost.sum())
                held = self._last if self._last is not None and self._last.shape == pts.shape else pts
                pts[lost] = held[lost]
                conf[lost] = 0.0
        self._last = pts
        return Reading(pts, conf)
