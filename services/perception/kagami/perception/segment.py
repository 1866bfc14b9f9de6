"""Foreground segmentation of a depth image: which pixels are the demonstrator (paper Section III).

The Section III detector works on the *silhouette* of the person in front of the time-of-flight
camera. This module finds it, with no learned model and no background image:

1. **Clean-up.** Non-finite or negative pixels count as no return (0); a 3x3 median filter removes
   single-pixel dropouts and most flying pixels (``cv2.medianBlur``, float32).
2. **Range gate.** Only returns between ``near_m`` and ``far_m`` (z-depth) are kept: the
   demonstrator stands 1–3.5 m from the camera, the room behind them is further away.
3. **Floor removal.** A plane is fitted (RANSAC, seeded, on a sparse grid of the image's lower
   quarter) and accepted as the floor when its normal is within ``floor_max_tilt_deg`` of the
   camera's up (``-y`` in the optical frame) and it carries at least ``floor_min_inliers`` of
   the samples; everything less than ``floor_clear_m`` above it is dropped (the feet go with it;
   the detector needs none of them).
4. **The demonstrator** is the connected component (8-connected, after a 3x3 opening that drops
   isolated pixels) with the **most pixels among those whose bounding box overlaps the central
   third of the image width**, that have at least ``min_area_px`` pixels and a person's size at
   their median depth (a wall or a table top is wider or flatter). Its pixels are then
   range-gated around its own median depth (``[median - ahead_m, median + behind_m]``), which
   removes flying pixels towards the background and anything touching the person in the image
   but well behind them.

5. **Background model** (optional, :mod:`.background`): given the empty scene's depth per pixel,
   pixels less than ``background_margin_m`` nearer than it are dropped with the range gate (before
   step 4 labels the components), so furniture at the person's distance (a chair touching them in the image) is not
   part of the silhouette. Without one, such furniture stays (the range gate and the floor plane
   remove only the room behind the person and the floor).

Pure numpy + OpenCV; no Zenoh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .pinhole import Intrinsics


@dataclass(frozen=True)
class SegmentConfig:
    """Parameters of :func:`segment_person` (metres unless stated)."""

    near_m: float = 0.5
    far_m: float = 3.5
    floor_rows: float = 0.25
    """Fraction of the image height (from the bottom) sampled for the floor plane."""
    floor_max_tilt_deg: float = 35.0
    floor_min_inliers: float = 0.35
    floor_inlier_m: float = 0.03
    floor_clear_m: float = 0.06
    floor_iterations: int = 48
    min_area_px: int = 250
    max_width_m: float = 2.4
    min_height_m: float = 0.5
    max_height_m: float = 2.6
    ahead_m: float = 1.2
    behind_m: float = 0.45
    background_margin_m: float = 0.10
    """With a background model: pixels less than this nearer than the empty scene are background."""


@dataclass(frozen=True)
class Segmentation:
    """The demonstrator's pixels: ``mask`` (H, W) bool, ``depth`` the cleaned image (metres, 0 = no
    return), ``median_m`` their median depth; ``reason`` says why ``mask`` is empty ("" when found)."""

    mask: np.ndarray
    depth: np.ndarray
    median_m: float
    reason: str = ""

    @property
    def found(self) -> bool:
        return not self.reason


def clean_depth(depth: np.ndarray) -> np.ndarray:
    """float32 copy with NaN/Inf/negative -> 0, then a 3x3 median (dropouts and flying pixels)."""
    d = np.asarray(depth, dtype=np.float32)
    d = np.where(np.isfinite(d) & (d > 0), d, np.float32(0.0)).astype(np.float32)
    return cv2.medianBlur(d, 3)


def foreground(depth: np.ndarray, background: np.ndarray | None, margin_m: float) -> np.ndarray:
    """Pixels with a return that are ``margin_m`` nearer than ``background`` (or where it is 0 or
    not finite: unknown); every pixel with a return when there is no background model."""
    has = depth > 0
    if background is None:
        return has
    if background.shape != depth.shape:
        raise ValueError(f"background is {background.shape[1]}x{background.shape[0]}, "
                         f"the frame {depth.shape[1]}x{depth.shape[0]}")
    return has & (~(background > 0) | (depth < background - margin_m))  # NaN counts as unknown


def floor_mask(depth: np.ndarray, intr: Intrinsics, cfg: SegmentConfig) -> np.ndarray:
    """Pixels less than ``floor_clear_m`` above the fitted floor plane (all False when none is found).

    RANSAC with every hypothesis at once: ``floor_iterations`` seeded triplets of the sparse grid
    give plane normals ``n`` (pointing up); those within ``floor_max_tilt_deg`` of up are counted
    against all samples in one matrix product and the best is kept. A pixel's height above the
    plane ``n·p + d`` with ``p = z (x̂, ŷ, 1)`` is ``z (n_x x̂ + n_y ŷ + n_z) + d``, ``x̂ = (u - cx)/fx``,
    ``ŷ = (v - cy)/fy``: a row term plus a column term, no point cloud is built."""
    h, w = depth.shape
    top = int(h * (1.0 - cfg.floor_rows))
    vs, us = np.mgrid[top:h:3, 0:w:4]
    z = depth[vs, us]
    ok = z > 0
    none = np.zeros_like(depth, dtype=bool)
    if ok.sum() < 30:
        return none
    pts = intr.back_project(us[ok], vs[ok], z[ok])
    rng = np.random.default_rng(0)
    tri = pts[rng.integers(0, len(pts), size=(cfg.floor_iterations, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    good = norm > 1e-9
    n = n[good] / norm[good, None]
    n *= np.where(n[:, 1] > 0, -1.0, 1.0)[:, None]  # up is -y in the optical frame
    up_ok = -n[:, 1] >= math.cos(math.radians(cfg.floor_max_tilt_deg))
    n, a = n[up_ok], tri[good][up_ok, 0]
    if len(n) == 0:
        return none
    d = -np.einsum("ij,ij->i", n, a)
    counts = (np.abs(pts @ n.T + d) < cfg.floor_inlier_m).sum(axis=0)
    best = int(np.argmax(counts))
    if counts[best] < cfg.floor_min_inliers * len(pts):
        return none
    nb, db = n[best], float(d[best])
    col = (nb[0] * (np.arange(w) - intr.cx) / intr.fx).astype(np.float32)
    row = (nb[1] * (np.arange(h) - intr.cy) / intr.fy + nb[2]).astype(np.float32)
    height = depth * (row[:, None] + col[None, :]) + np.float32(db)
    return (depth > 0) & (height < cfg.floor_clear_m)


def pick_component(mask: np.ndarray, depth: np.ndarray, fx: float, cfg: SegmentConfig) -> np.ndarray | None:
    """The largest 8-connected component of ``mask`` whose bounding box overlaps the central third
    of the width, that has at least ``min_area_px`` pixels and whose size at its median depth is a
    person's (at most ``max_width_m`` wide, ``min_height_m``..``max_height_m`` tall); None if none."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    w = mask.shape[1]
    lo, hi = w / 3.0, 2.0 * w / 3.0
    order = sorted(range(1, n), key=lambda k: -int(stats[k, cv2.CC_STAT_AREA]))
    for k in order:
        x, _, bw, bh, area = stats[k]
        if area < cfg.min_area_px:
            break
        if not (x < hi and x + bw > lo):
            continue
        comp = labels == k
        per_m = fx / float(np.median(depth[comp]))
        if bw / per_m <= cfg.max_width_m and cfg.min_height_m <= bh / per_m <= cfg.max_height_m:
            return comp
    return None


def segment_person(depth: np.ndarray, intr: Intrinsics, cfg: SegmentConfig = SegmentConfig(),
                   background: np.ndarray | None = None) -> Segmentation:
    """The demonstrator's silhouette in ``depth`` (H, W z-depth, metres; see the module rules);
    ``background`` (H, W metres, 0 = unknown; :mod:`.background`) removes the empty scene first."""
    d = np.asarray(depth)
    empty = np.zeros(d.shape[:2] if d.ndim >= 2 else (0, 0), dtype=bool)
    if d.ndim != 2 or d.size == 0:
        return Segmentation(empty, np.zeros(empty.shape, np.float32), 0.0, f"depth image has shape {d.shape}")
    if d.shape != (intr.height, intr.width):
        return Segmentation(empty, np.zeros(d.shape, np.float32), 0.0,
                            f"depth image is {d.shape[1]}x{d.shape[0]}, intrinsics are {intr.width}x{intr.height}")
    clean = clean_depth(d)
    if not (clean > 0).any():
        return Segmentation(empty, clean, 0.0, "no depth returns in the frame")
    if background is not None and background.shape != clean.shape:
        return Segmentation(empty, clean, 0.0, f"background model is {background.shape[1]}x{background.shape[0]}, "
                                               f"the frame {clean.shape[1]}x{clean.shape[0]}")
    gated = (clean >= cfg.near_m) & (clean <= cfg.far_m) & ~floor_mask(clean, intr, cfg)
    if background is not None:
        gated &= foreground(clean, background, cfg.background_margin_m)
    gated = cv2.morphologyEx(gated.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)).astype(bool)
    comp = pick_component(gated, clean, intr.fx, cfg)
    if comp is None:
        return Segmentation(empty, clean, 0.0, f"nobody in view (no blob of {cfg.min_area_px}+ px "
                                               f"within {cfg.near_m}-{cfg.far_m} m near the image centre "
                                               "with a person's size)")
    med = float(np.median(clean[comp]))
    mask = comp & (clean >= med - cfg.ahead_m) & (clean <= med + cfg.behind_m)
    return Segmentation(mask, clean, med)
