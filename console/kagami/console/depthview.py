"""The live depth view: a depth image, colour-mapped and downsampled, with the detector's keypoints.

Pure numpy (no viser, no Zenoh): :func:`depth_view` turns one depth frame (``DepthImage.to_array``,
uint16 millimetres or float32 metres, 0 / NaN = no return) and the keypoints detected in it
(``perception/depth/keypoints``: optical frame x right, y down, z forward) into an RGB picture.

* **Downsampling** by an integer stride ``s = ceil(width / max_width)`` (every ``s``-th pixel: a
  view, no filtering; the picture is for the eye). Pixel ``u`` of the frame is at ``(u + 0.5) / s -
  0.5`` in the picture.
* **Colours**: depth ``near_m`` (red) … ``far_m`` (blue) through yellow, green and cyan; no return
  (and anything outside the range) is black.
* **Keypoints** are projected with the frame's intrinsics, ``u = fx x / z + cx``, ``v = fy y / z +
  cy`` (a point with confidence 0, or not in front of the camera, is skipped), drawn as discs
  (the person's left green, right red, the midline white) joined by the skeleton's bones.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MM_PER_M = 1000.0

_STOPS = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
_COLOURS = np.array([[230, 40, 40], [250, 220, 40], [60, 200, 80], [40, 200, 230], [40, 60, 220]], float)

BONES: tuple[tuple[str, str], ...] = (
    ("head", "neck"), ("neck", "left_shoulder"), ("neck", "right_shoulder"), ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"), ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("neck", "waist"))
"""Segments drawn between the keypoints (when both ends are found)."""

LEFT, RIGHT, MIDDLE = (60, 220, 90), (235, 60, 60), (255, 255, 255)


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics of the frame, pixels (``DepthImage.fx, fy, cx, cy``)."""

    fx: float
    fy: float
    cx: float
    cy: float


def metres(pixels: np.ndarray) -> np.ndarray:
    """float32 metres of a uint16-millimetre or float32-metre image; no return (0, NaN) -> 0."""
    a = np.asarray(pixels)
    m = a.astype(np.float32) / np.float32(MM_PER_M) if a.dtype == np.uint16 else a.astype(np.float32, copy=False)
    return np.where(np.isfinite(m) & (m > 0), m, np.float32(0.0))


def stride_for(width: int, max_width: int) -> int:
    """The integer step that brings ``width`` to at most ``max_width`` pixels."""
    if max_width < 1:
        raise ValueError(f"max_width must be >= 1, got {max_width}")
    return max(1, math.ceil(width / max_width))


def colorize(depth_m: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """(H, W, 3) uint8: ``near_m`` red … ``far_m`` blue; 0 and out-of-range pixels black."""
    if not far_m > near_m:
        raise ValueError(f"far_m ({far_m}) must be larger than near_m ({near_m})")
    t = (depth_m - near_m) / (far_m - near_m)
    rgb = np.stack([np.interp(t, _STOPS, _COLOURS[:, c]) for c in range(3)], axis=-1).astype(np.uint8)
    rgb[~((depth_m > 0) & (t >= 0.0) & (t <= 1.0))] = 0
    return rgb


def project(points: Sequence[Sequence[float]], confidence: Sequence[float], cam: Camera,
            stride: int = 1) -> list[tuple[float, float] | None]:
    """Picture pixel (u, v) of each keypoint, None when its confidence is 0 or it is not in front
    of the camera: ``u = fx x / z + cx``, ``v = fy y / z + cy``, then ``(u + 0.5) / stride - 0.5``."""
    out: list[tuple[float, float] | None] = []
    for p, c in zip(points, confidence, strict=True):
        x, y, z = (float(p[0]), float(p[1]), float(p[2]))
        if not (c > 0 and z > 1e-6 and math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            out.append(None)
            continue
        u, v = cam.fx * x / z + cam.cx, cam.fy * y / z + cam.cy
        out.append(((u + 0.5) / stride - 0.5, (v + 0.5) / stride - 0.5))
    return out


def colour_of(name: str) -> tuple[int, int, int]:
    """Disc colour of a keypoint: the person's left green, right red, the midline white."""
    return LEFT if name.startswith("left") else RIGHT if name.startswith("right") else MIDDLE


def draw_disc(rgb: np.ndarray, uv: tuple[float, float], radius: float, colour: tuple[int, int, int]) -> None:
    """Fill a disc (with a one-pixel black rim) centred on ``uv`` = (u, v), clipped to the picture."""
    h, w = rgb.shape[:2]
    u, v = uv
    r = radius + 1.0
    u0, u1 = max(int(math.floor(u - r)), 0), min(int(math.ceil(u + r)) + 1, w)
    v0, v1 = max(int(math.floor(v - r)), 0), min(int(math.ceil(v + r)) + 1, h)
    if u0 >= u1 or v0 >= v1:
        return
    vs, us = np.mgrid[v0:v1, u0:u1]
    d2 = (us - u) ** 2 + (vs - v) ** 2
    patch = rgb[v0:v1, u0:u1]
    patch[d2 <= r * r] = 0
    patch[d2 <= radius * radius] = colour


def draw_line(rgb: np.ndarray, a: tuple[float, float], b: tuple[float, float], colour: tuple[int, int, int]) -> None:
    """A one-pixel line from ``a`` to ``b`` (points sampled every half pixel), clipped."""
    h, w = rgb.shape[:2]
    n = max(int(2 * math.hypot(b[0] - a[0], b[1] - a[1])), 1) + 1
    t = np.linspace(0.0, 1.0, n)
    us = np.rint(a[0] + t * (b[0] - a[0])).astype(int)
    vs = np.rint(a[1] + t * (b[1] - a[1])).astype(int)
    keep = (us >= 0) & (us < w) & (vs >= 0) & (vs < h)
    rgb[vs[keep], us[keep]] = colour


def draw_keypoints(rgb: np.ndarray, names: Sequence[str], pixels: Sequence[tuple[float, float] | None],
                   radius: float = 2.5) -> None:
    """Bones between found keypoints, then a disc per keypoint (in place)."""
    at = {n: p for n, p in zip(names, pixels, strict=True) if p is not None}
    for a, b in BONES:
        if a in at and b in at:
            draw_line(rgb, at[a], at[b], (255, 255, 255))
    for n, p in at.items():
        draw_disc(rgb, p, radius, colour_of(n))


def depth_view(pixels: np.ndarray, cam: Camera, *, names: Sequence[str] = (), points: Sequence[Sequence[float]] = (),
               confidence: Sequence[float] = (), max_width: int = 160, near_m: float = 0.5,
               far_m: float = 4.5) -> np.ndarray:
    """The picture of one frame (H/s, W/s, 3) uint8 with its keypoints drawn (see the module doc)."""
    a = np.asarray(pixels)
    if a.ndim != 2 or a.size == 0:
        raise ValueError(f"a depth image is a non-empty 2-D array, got shape {a.shape}")
    s = stride_for(a.shape[1], max_width)
    rgb = colorize(metres(a[::s, ::s]), near_m, far_m)
    if names:
        draw_keypoints(rgb, names, project(points, confidence, cam, s), radius=max(1.5, 2.5 * rgb.shape[1] / 320))
    return rgb
