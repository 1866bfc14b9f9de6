"""Torso and head blob fitting: head, neck, shoulders and waist from the silhouette (paper Section III).

Section III finds the non-extremum keypoints "by fitting shapes to the torso and head blobs;
once the torso (face) blob is located, keypoints associated with it (shoulder points, belly
point, head point) are identified". Here, on the demonstrator's silhouette ``M`` (from
:mod:`.segment`) with ``s`` pixels per metre at the person's median depth (``s = fx / Z``):

* **Blobs.** ``M`` is opened with a disc of ``open_radius_m``: limbs, hands and the neck (all
  thinner than the disc) vanish, the torso (with the upper legs) and the head stay. The torso blob
  is the largest piece with every piece of at least a quarter its size (a narrow waist parts chest
  and pelvis); the head blob is the topmost of the smaller pieces above it near its centre column,
  and pieces between the head and the torso are the chest (a narrow waist parted it from the
  pelvis, which is then the largest piece) and join the torso (if the head merged with the torso,
  the blob's top ``head_fallback_m`` is taken, with low confidence).
* **Shoulder line.** From the head blob's bottom, rows of ``M`` are scanned downwards following the
  run of pixels through the neck (its centre, while the run is at most ``neck_max_m`` wide); the
  first row whose run reaches ``shoulder_min_half_m`` on *both* sides of the neck's centre is the
  top of the shoulders (an upper arm raised beside the head widens one side only). The shoulder
  joints lie ``girdle_r_m`` below it and ``girdle_r_m`` inside the run's ends (the shoulder is a
  rounded cap over the joint). An arm held out sideways makes its side's run too long (over
  ``max_shoulder_half_m``), and an arm raised or held against the body makes it longer than the
  other (by over ``shoulder_asym_m``): that side mirrors the other about the midline (shoulders
  are symmetric); with both arms out the prior ``prior_shoulder_half_m`` is used.
* **Midline**: the torso blob's median column over ``chest_m`` below the shoulder line (the chest
  is symmetric, the neck's run is not when an arm is raised beside the head).
* **Neck** = the shoulder line's midpoint on the midline. **Waist** (the pelvis centre):
  ``crotch_to_waist_m`` above the crotch (the top of the gap between the legs on the midline)
  when that is within ``waist_below_shoulder_m`` of the shoulder line; else (legs merged in the
  image, no crotch) the prior ``prior_waist_below_m`` below the shoulders, with low confidence.
* **3-D.** Each keypoint is back-projected (:meth:`~.pinhole.Intrinsics.back_project`) at the
  median depth of the silhouette around its pixel (surfaces in front of the torso, such as a
  hand, are ignored), pushed ``*_depth_m`` behind the surface: a joint lies inside the body.

Default sizes are those of an average adult (:class:`~.humanbody.BodyShape`); image rows go down,
so "above" is a smaller ``v``. Pure numpy + OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .pinhole import Intrinsics


@dataclass(frozen=True)
class TorsoConfig:
    """Body-model sizes for the blob fits (metres)."""

    open_radius_m: float = 0.075
    head_fallback_m: float = 0.20
    shoulder_min_half_m: float = 0.11
    shoulder_scan_m: float = 0.40
    neck_max_m: float = 0.16
    girdle_r_m: float = 0.055
    min_shoulder_half_m: float = 0.08
    max_shoulder_half_m: float = 0.26
    prior_shoulder_half_m: float = 0.19
    shoulder_asym_m: float = 0.03
    """Shoulders are symmetric about the midline: when the two half widths differ by more than
    this, the longer side carries an arm (raised, or held against the body) and takes the shorter."""
    chest_m: float = 0.25
    """The midline is the torso blob's median column over this far below the shoulder line."""
    crotch_to_waist_m: float = 0.17
    waist_below_shoulder_m: tuple[float, float] = (0.30, 0.58)
    prior_waist_below_m: float = 0.42
    head_depth_m: float = 0.10
    neck_depth_m: float = 0.06
    shoulder_depth_m: float = 0.055
    waist_depth_m: float = 0.10
    window_m: float = 0.03
    front_ignore_m: float = 0.12


@dataclass(frozen=True)
class Torso:
    """The torso fit. Points are optical-frame (3,) arrays or None; ``*_conf`` in [0, 1].

    ``shoulders`` are ordered (image left, image right); ``shoulder_px`` likewise as (u, v).
    ``core`` is the opened torso and head blobs (the parts the arms leave), ``torso_z`` the torso
    blob's median depth, ``scale`` pixels per metre at the person.
    """

    head: np.ndarray | None
    neck: np.ndarray | None
    shoulders: tuple[np.ndarray, np.ndarray]
    waist: np.ndarray | None
    head_conf: float
    neck_conf: float
    shoulder_conf: tuple[float, float]
    waist_conf: float
    shoulder_px: tuple[tuple[float, float], tuple[float, float]]
    midline_u: float
    core: np.ndarray
    torso_z: float
    scale: float
    head_top_v: float = 0.0
    """Image row of the top of the head (the head blob's, else the torso blob's; rows above it hold only raised arms)."""


def disc(radius_px: int) -> np.ndarray:
    r = max(int(radius_px), 1)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def run_through(row: np.ndarray, col: int, slack: int) -> tuple[int, int] | None:
    """The run of True pixels of ``row`` containing ``col`` (or the nearest within ``slack``): (first, last)."""
    w = row.shape[0]
    if not row[col]:
        lo, hi = max(col - slack, 0), min(col + slack + 1, w)
        hits = np.flatnonzero(row[lo:hi])
        if hits.size == 0:
            return None
        col = lo + int(hits[np.argmin(np.abs(hits + lo - col))])
    off = np.flatnonzero(~row[col::-1])
    first = col - (int(off[0]) - 1) if off.size else 0
    off = np.flatnonzero(~row[col:])
    last = col + int(off[0]) - 1 if off.size else w - 1
    return first, last


def surface_depth(seg_depth: np.ndarray, mask: np.ndarray, u: float, v: float, half: int, torso_z: float,
                  front_ignore_m: float) -> float:
    """Median depth of the silhouette in a window around (u, v), ignoring surfaces well in front of
    the torso (a hand); ``torso_z`` when the window holds none."""
    h, w = mask.shape
    iu, iv = int(round(u)), int(round(v))
    v0, v1, u0, u1 = max(iv - half, 0), min(iv + half + 1, h), max(iu - half, 0), min(iu + half + 1, w)
    z = seg_depth[v0:v1, u0:u1][mask[v0:v1, u0:u1]]
    z = z[z >= torso_z - front_ignore_m]
    return float(np.median(z)) if z.size else torso_z


def blobs(mask: np.ndarray, radius_px: int, big_fraction: float = 0.25) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """(torso blob, head blob or None, opened image) of the silhouette opened with a disc; the
    torso is every piece of at least ``big_fraction`` of the largest (a narrow waist can part the
    chest from the pelvis and legs)."""
    opened = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, disc(radius_px))
    n, labels, stats, cents = cv2.connectedComponentsWithStats(opened, connectivity=8)
    if n <= 1:
        return np.zeros_like(mask), None, opened.astype(bool)
    areas = stats[1:, cv2.CC_STAT_AREA]
    big = [1 + int(j) for j in np.flatnonzero(areas >= big_fraction * areas.max())]
    torso = np.isin(labels, big)
    top = min(int(stats[k, cv2.CC_STAT_TOP]) for k in big)
    cu = float(np.nonzero(torso)[1].mean())
    min_area = 0.5 * np.pi * radius_px ** 2
    above = [j for j in range(1, n) if j not in big and stats[j, cv2.CC_STAT_AREA] >= min_area
             and stats[j, cv2.CC_STAT_TOP] + stats[j, cv2.CC_STAT_HEIGHT] <= top + 2 * radius_px
             and cents[j][1] < top and abs(cents[j][0] - cu) < 4 * radius_px]
    if not above:
        return torso, None, opened.astype(bool)
    best = min(above, key=lambda j: int(stats[j, cv2.CC_STAT_TOP]))  # the head is on top
    head_bottom = stats[best, cv2.CC_STAT_TOP] + stats[best, cv2.CC_STAT_HEIGHT]
    chest = [j for j in above if j != best and stats[j, cv2.CC_STAT_TOP] >= head_bottom - radius_px]
    if chest:  # a narrow waist parted the chest from the pelvis: the chest is torso too
        torso = np.isin(labels, big + chest)
    return torso, labels == best, opened.astype(bool)


def fit_torso(mask: np.ndarray, depth: np.ndarray, median_m: float, intr: Intrinsics,
              cfg: TorsoConfig = TorsoConfig()) -> Torso | None:
    """The torso and head fit of a silhouette (see the module doc); None when no torso blob exists."""
    s = intr.fx / median_m
    torso, head, opened = blobs(mask, int(round(cfg.open_radius_m * s)))
    if not torso.any():
        return None
    torso_z = float(np.median(depth[torso]))
    vs, us = np.nonzero(torso)
    top = int(vs.min())
    if head is not None:
        hv, hu = np.nonzero(head)
        head_uv = (float(hu.mean()), float(hv.mean()))
        head_conf, scan_from, head_top = 0.9, int(hv.max()), float(hv.min())
    else:
        band = vs <= top + cfg.head_fallback_m * s
        head_uv = (float(us[band].mean()), float(vs[band].mean()))
        head_conf, scan_from, head_top = 0.3, top, float(top)
    col = int(round(head_uv[0]))
    slack = max(int(0.05 * s), 2)
    midline = float(col)
    shoulder_top = None
    for v in range(scan_from, min(scan_from + int(cfg.shoulder_scan_m * s), mask.shape[0])):
        run = run_through(mask[v], col, slack)
        if run is None:
            continue
        if min(midline - run[0], run[1] - midline) + 0.5 >= cfg.shoulder_min_half_m * s:
            shoulder_top = v  # wide on both sides (an arm raised beside the head widens one only)
            break
        if run[1] - run[0] + 1 <= cfg.neck_max_m * s:  # follow the neck, not a neck joined to an arm
            midline = 0.5 * (run[0] + run[1])
            col = int(round(midline))
    if shoulder_top is None:
        shoulder_top, shoulder_found = top, False
    else:
        shoulder_found = True
    v_s = min(shoulder_top + cfg.girdle_r_m * s, mask.shape[0] - 1)
    midline = chest_midline(torso, v_s, s, cfg, midline)
    run = run_through(mask[int(round(v_s))], int(round(midline)), slack)
    halves, confs = shoulder_halves(run, midline, s, cfg)
    if not shoulder_found:
        confs = (min(confs[0], 0.3), min(confs[1], 0.3))
    shoulder_px = ((midline - halves[0] * s, v_s), (midline + halves[1] * s, v_s))
    half = max(int(cfg.window_m * s), 1)

    def lift(u: float, v: float, behind: float) -> np.ndarray:
        z = surface_depth(depth, mask, u, v, half, torso_z, cfg.front_ignore_m) + behind
        return intr.back_project(u, v, z)

    waist_v, waist_conf = waist_row(mask, midline, v_s, s, cfg)
    return Torso(
        head=lift(*head_uv, cfg.head_depth_m), neck=lift(midline, v_s, cfg.neck_depth_m),
        shoulders=(lift(*shoulder_px[0], cfg.shoulder_depth_m), lift(*shoulder_px[1], cfg.shoulder_depth_m)),
        waist=lift(midline, waist_v, cfg.waist_depth_m),
        head_conf=head_conf, neck_conf=0.8 if shoulder_found else 0.3, shoulder_conf=confs, waist_conf=waist_conf,
        shoulder_px=shoulder_px, midline_u=midline, core=opened, torso_z=torso_z, scale=s,
        head_top_v=head_top)


def chest_midline(torso: np.ndarray, v_s: float, s: float, cfg: TorsoConfig, fallback: float) -> float:
    """The body's midline column: the median column of the torso blob over ``chest_m`` below the
    shoulder row (an arm raised beside the head widens the neck's run, never the chest); the
    neck's midline when the blob has no pixels there."""
    v0 = int(round(v_s))
    cols = np.nonzero(torso[v0:v0 + max(int(cfg.chest_m * s), 1)])[1]
    return float(np.median(cols)) if cols.size else fallback


def shoulder_halves(run: tuple[int, int] | None, midline: float, s: float,
                    cfg: TorsoConfig) -> tuple[tuple[float, float], tuple[float, float]]:
    """Half shoulder widths (image left, image right; metres) and their confidences from the run
    of the shoulder row: each end ``girdle_r_m`` inside; a side out of range mirrors the other."""
    if run is None:
        p = cfg.prior_shoulder_half_m
        return (p, p), (0.3, 0.3)
    ext = ((midline - run[0] + 0.5) / s - cfg.girdle_r_m, (run[1] - midline + 0.5) / s - cfg.girdle_r_m)
    ok = [cfg.min_shoulder_half_m <= e <= cfg.max_shoulder_half_m for e in ext]
    if ok[0] and ok[1]:
        if ext[0] > ext[1] + cfg.shoulder_asym_m:
            return (ext[1], ext[1]), (0.7, 0.9)
        if ext[1] > ext[0] + cfg.shoulder_asym_m:
            return (ext[0], ext[0]), (0.9, 0.7)
        return ext, (0.9, 0.9)
    if ok[0]:
        return (ext[0], ext[0]), (0.9, 0.6)
    if ok[1]:
        return (ext[1], ext[1]), (0.6, 0.9)
    p = cfg.prior_shoulder_half_m
    return (p, p), (0.4, 0.4)


def waist_row(mask: np.ndarray, midline: float, v_s: float, s: float, cfg: TorsoConfig) -> tuple[float, float]:
    """Waist row and confidence: ``crotch_to_waist_m`` above the crotch on the midline, else the prior."""
    lo, hi = cfg.waist_below_shoulder_m
    c = int(round(midline))
    strip = mask[:, max(c - 1, 0):c + 2].any(axis=1)
    start = int(v_s + lo * s)
    stop = min(int(v_s + (hi + cfg.crotch_to_waist_m + 0.25) * s), mask.shape[0] - 1)
    for v in range(start, stop):
        if not strip[v] and not strip[v + 1]:
            waist = v - cfg.crotch_to_waist_m * s
            if v_s + lo * s <= waist <= v_s + hi * s:
                return float(waist), 0.7
            break
    return v_s + cfg.prior_waist_below_m * s, 0.4
