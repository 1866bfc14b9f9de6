"""Time-of-flight sensor noise: make a clean rendered depth image look like a real ToF camera's.

Paper Section III's body tracking runs on a time-of-flight camera; a detector tuned on perfect
renders would meet a harsher image in practice. The effects, each a pure function of the depth
image (float32 metres, z-depth, **0 = no return**) and a seeded ``numpy.random.Generator``, each
switched off by a zero parameter:

* :func:`flying_pixels` — at a depth discontinuity a ToF pixel integrates light from both the
  foreground and the background and reports a depth in between ("flying" or "mixed" pixels). A
  pixel is on an edge when the valid depths in its 3x3 neighbourhood span more than
  ``edge_jump_m``; with probability ``flying_prob`` it takes ``lo + w (hi - lo)``, ``w`` uniform
  in [0, 1), ``lo``/``hi`` the nearest and farthest depths of that neighbourhood.
* :func:`range_noise` — zero-mean Gaussian noise on each valid pixel with a standard deviation
  that grows with range, ``sigma(z) = sigma_0_m + sigma_quad * z**2`` (the returned signal
  falls as 1/z², so the phase noise grows about quadratically). The defaults (1 mm + 1 mm/m²:
  2 mm at 1 m, 5 mm at 2 m, 10 mm at 3 m, 17 mm at 4 m) sit within typical figures, quoted as
  approximate: Microsoft Azure Kinect DK hardware specification, random error standard
  deviation ≤ 17 mm (NFOV, up to its ~4 m operating range), systematic error < 11 mm + 0.1 %
  of distance; Kinect v2 measurements (Fankhauser et al., "Kinect v2 for mobile robot
  navigation: evaluation and modeling", ICAR 2015) of a few millimetres at 1 m growing
  roughly quadratically with distance. A ToF camera measures along each pixel's ray: given the
  image's ``ray_scale`` (ray length per metre of z-depth, :meth:`Intrinsics.ray_scale
  <kagami.perception.pinhole.Intrinsics.ray_scale>`), the range is ``r = z * ray_scale`` and the
  z-depth noise ``sigma(r) / ray_scale``; without it every pixel is treated as on the axis.
* :func:`range_gate` — no return (0) at a range (``r``, as above) nearer than ``min_range_m``
  or beyond ``max_range_m`` (0 = no limit): the camera's operating range (Azure Kinect NFOV unbinned 0.5-3.86 m, binned
  0.5-5.46 m; Kinect v2 0.5-4.5 m). The defaults (0.25 m, 6 m) keep the whole simulated room
  in range (its wall is 4 m away in z-depth, 5.3 m along the rays to the image corners).
* :func:`dropouts` — each valid pixel independently gives no return with probability
  ``pixel_dropout`` (low-reflectance or saturated pixels).

:func:`apply_noise` runs them in that order (mixing is optical, noise is measurement, the gate
and dropouts decide what is reported). :data:`PRESETS`: ``default`` (:class:`ToFNoise` as
shipped) and ``none`` (every effect off: the output equals the input).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np


@dataclass(frozen=True)
class ToFNoise:
    """Parameters of the ToF noise model (each also usable as a service option of the same name)."""

    sigma_0_m: float = field(default=0.001, metadata={
        "help": "ToF noise: range-independent depth noise standard deviation, metres (0: off with sigma_quad 0)"})
    sigma_quad: float = field(default=0.001, metadata={
        "help": "ToF noise: noise growth, metres per square metre of range: sigma = sigma_0_m + sigma_quad z^2"})
    flying_prob: float = field(default=0.5, metadata={
        "help": "ToF noise: probability that an edge pixel reports a depth between the two surfaces (0: off)"})
    edge_jump_m: float = field(default=0.10, metadata={
        "help": "ToF noise: depth jump within a 3x3 neighbourhood that makes a pixel an edge pixel, metres"})
    pixel_dropout: float = field(default=0.01, metadata={
        "help": "ToF noise: probability that a pixel gives no return (0: off)"})
    min_range_m: float = field(default=0.25, metadata={
        "help": "ToF noise: no return nearer than this, metres (0: off)"})
    max_range_m: float = field(default=6.0, metadata={
        "help": "ToF noise: no return beyond this, metres (0: no limit)"})

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"ToF noise {f.name} must be a finite number >= 0, got {v!r}")
        for name in ("flying_prob", "pixel_dropout"):
            if getattr(self, name) > 1:
                raise ValueError(f"ToF noise {name} must be a probability in [0, 1], got {getattr(self, name)!r}")
        if self.edge_jump_m == 0:
            raise ValueError("ToF noise edge_jump_m must be positive")
        if self.max_range_m and self.max_range_m <= self.min_range_m:
            raise ValueError(f"ToF noise max_range_m ({self.max_range_m}) must exceed min_range_m ({self.min_range_m})")

    @property
    def is_identity(self) -> bool:
        """True when every effect is off (the output equals the input)."""
        return not (self.sigma_0_m or self.sigma_quad or self.flying_prob or self.pixel_dropout
                    or self.min_range_m or self.max_range_m)


NONE = ToFNoise(sigma_0_m=0.0, sigma_quad=0.0, flying_prob=0.0, pixel_dropout=0.0, min_range_m=0.0, max_range_m=0.0)
PRESETS: dict[str, ToFNoise] = {"default": ToFNoise(), "none": NONE}
"""Named noise settings (``--noise default|none``)."""


def noise_preset(name: str) -> ToFNoise:
    """The :data:`PRESETS` entry ``name`` (ValueError naming the choices otherwise)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown noise preset {name!r}; use {' | '.join(PRESETS)}") from None


def check_depth(depth: np.ndarray) -> np.ndarray:
    """``depth`` as a float32 (H, W) array; ValueError for another shape, NaN/Inf or negative values."""
    d = np.asarray(depth)
    if d.ndim != 2 or d.shape[0] < 1 or d.shape[1] < 1:
        raise ValueError(f"a depth image must be 2-D (H, W), got shape {d.shape}")
    if not np.issubdtype(d.dtype, np.floating):
        raise ValueError(f"a depth image must hold float metres, got {d.dtype}")
    d = d.astype(np.float32, copy=False)
    if not np.isfinite(d).all():
        raise ValueError("a depth image must be finite (no return is 0, not NaN/Inf)")
    if (d < 0).any():
        raise ValueError("a depth image must not hold negative depths")
    return d


def sigma_at(z: np.ndarray | float, sigma_0_m: float, sigma_quad: float) -> np.ndarray | float:
    """Noise standard deviation (metres) at z-depth ``z``."""
    return sigma_0_m + sigma_quad * np.square(z)


def _scale(depth: np.ndarray, ray_scale: np.ndarray | None) -> np.ndarray | np.float32:
    if ray_scale is None:
        return np.float32(1.0)
    if ray_scale.shape != depth.shape:
        raise ValueError(f"ray_scale is {ray_scale.shape}, the depth image {depth.shape}")
    return ray_scale.astype(np.float32, copy=False)


def range_noise(depth: np.ndarray, sigma_0_m: float, sigma_quad: float, rng: np.random.Generator,
                ray_scale: np.ndarray | None = None) -> np.ndarray:
    """Range-dependent Gaussian noise on every valid pixel (no-return pixels stay 0): along each
    ray, ``sigma(r)`` at range ``r = z * ray_scale``, so ``sigma(r) / ray_scale`` in z-depth."""
    d = check_depth(depth)
    valid = d > 0
    scale = _scale(d, ray_scale)
    sigma = (sigma_at(d * scale, sigma_0_m, sigma_quad) / scale).astype(np.float32)
    noise = rng.standard_normal(d.shape, dtype=np.float32) * sigma
    out = np.where(valid, d + noise, np.float32(0.0))
    return np.where(valid, np.maximum(out, np.float32(1e-4)), out).astype(np.float32)


def neighbourhood_span(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest and farthest valid depth in each pixel's 3x3 neighbourhood (invalid pixels: 0, 0)."""
    d = check_depth(depth)
    valid = d > 0
    near = np.pad(np.where(valid, d, np.inf), 1, constant_values=np.inf)
    far = np.pad(np.where(valid, d, -np.inf), 1, constant_values=-np.inf)
    h, w = d.shape
    lo = np.full(d.shape, np.inf, dtype=np.float32)
    hi = np.full(d.shape, -np.inf, dtype=np.float32)
    for dy in range(3):
        for dx in range(3):
            np.minimum(lo, near[dy:dy + h, dx:dx + w], out=lo)
            np.maximum(hi, far[dy:dy + h, dx:dx + w], out=hi)
    return np.where(valid, lo, 0.0).astype(np.float32), np.where(valid, hi, 0.0).astype(np.float32)


def edge_mask(depth: np.ndarray, edge_jump_m: float) -> np.ndarray:
    """Valid pixels whose 3x3 neighbourhood spans a depth jump larger than ``edge_jump_m``."""
    lo, hi = neighbourhood_span(depth)
    return (hi - lo) > edge_jump_m


def flying_pixels(depth: np.ndarray, flying_prob: float, edge_jump_m: float,
                  rng: np.random.Generator) -> np.ndarray:
    """Edge pixels that, with probability ``flying_prob``, report a depth between the two surfaces."""
    d = check_depth(depth)
    lo, hi = neighbourhood_span(d)
    edge = (hi - lo) > edge_jump_m
    pick = edge & (rng.random(d.shape, dtype=np.float32) < flying_prob)
    w = rng.random(d.shape, dtype=np.float32)
    return np.where(pick, lo + w * (hi - lo), d).astype(np.float32)


def range_gate(depth: np.ndarray, min_range_m: float, max_range_m: float,
               ray_scale: np.ndarray | None = None) -> np.ndarray:
    """No return (0) at a range ``z * ray_scale`` nearer than ``min_range_m`` or beyond
    ``max_range_m`` (0: no limit)."""
    d = check_depth(depth)
    r = d * _scale(d, ray_scale)
    out = r < min_range_m
    if max_range_m > 0:
        out |= r > max_range_m
    return np.where(out, np.float32(0.0), d)


def dropouts(depth: np.ndarray, pixel_dropout: float, rng: np.random.Generator) -> np.ndarray:
    """Each pixel independently gives no return (0) with probability ``pixel_dropout``."""
    d = check_depth(depth)
    return np.where(rng.random(d.shape, dtype=np.float32) < pixel_dropout, np.float32(0.0), d)


def apply_noise(depth: np.ndarray, noise: ToFNoise, rng: np.random.Generator,
                ray_scale: np.ndarray | None = None) -> np.ndarray:
    """Every enabled effect, in order: flying pixels, range noise, range gate, dropouts
    (``ray_scale``: see :func:`range_noise`; None treats every pixel as on the axis)."""
    d = check_depth(depth)
    if noise.is_identity:
        return d.copy()
    if noise.flying_prob:
        d = flying_pixels(d, noise.flying_prob, noise.edge_jump_m, rng)
    if noise.sigma_0_m or noise.sigma_quad:
        d = range_noise(d, noise.sigma_0_m, noise.sigma_quad, rng, ray_scale)
    if noise.min_range_m or noise.max_range_m:
        d = range_gate(d, noise.min_range_m, noise.max_range_m, ray_scale)
    if noise.pixel_dropout:
        d = dropouts(d, noise.pixel_dropout, rng)
    return d
