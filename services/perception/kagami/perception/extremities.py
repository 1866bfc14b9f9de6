"""Extremities: hands (wrists) and elbows from the silhouette's skeleton and the closest points (Section III).

Section III: "for extremum key points, we use endpoints of the skeletal structure of the human
body silhouette and points that are singularly closest to the camera in a depth image as
candidates". Two kinds of candidates per arm, given the torso fit (:mod:`.torso`):

* **Skeleton endpoint.** The silhouette minus the (slightly dilated) torso and head blobs leaves
  the limbs. The arm of a shoulder is the largest such piece that comes within ``attach_m`` of the
  shoulder pixel (and not of the other one; with none, within ``attach_far_m`` and on its side of
  the body: an arm hanging against the body, whose upper part the torso blob took); where the arm
  touched the torso the blob took a stretch of it, so pieces within ``chain_gap_m`` of the path's
  end are joined on (unless the path already spans ``complete_m``, a whole arm: a hanging hand
  beside a thigh piece). It is thinned (``skimage.morphology.skeletonize``), cut where it gets
  farther from the shoulder than the arm's reach (the arm-length prior, ``min_reach_m``,
  ``reach_to_span``), lifted to 3-D at a low percentile of the depth around each pixel,
  and walked from the skeleton pixel nearest the shoulder; the farthest skeleton pixel along the
  skeleton is the hand's end (spurs are never on the longest path), ``hand_back_m`` back along
  the path is the wrist. The **elbow** is the path point farthest from the shoulder–wrist chord
  when the arm is bent by at least ``bend_min_m``, else the point at ``upper_ratio`` of the
  path's length (a straight arm shows no bend).
* **Closest to the camera.** A hand in front of the torso leaves no limb piece; it is found as a
  blob at least ``front_m`` nearer than the torso: its nearest pixels (within ``tip_band_m`` of
  its minimum depth) are the hand's end, the wrist lies about ``hand_back_m`` behind it along
  the blob. A blob straddling the midline with no other candidate (hands together) is split at
  the midline into two. Candidates go to the nearer shoulder (one per side). The elbow of such
  an arm is the point (of the blob, the arm's skeleton, or the silhouette at least ``ahead_m``
  in front of the torso) whose distances to the shoulder and the wrist best match the upper arm
  and forearm lengths (``upper_to_span``, ``fore_to_span`` of the shoulder span).

Skeleton and blob points are surfaces; joints are ``limb_depth_m`` behind them. Pure numpy,
OpenCV and scikit-image.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np
from skimage.morphology import skeletonize

from .pinhole import Intrinsics
from .torso import Torso

_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


@dataclass(frozen=True)
class ArmConfig:
    """Parameters of the hand and elbow search (metres unless stated)."""

    core_margin_px: int = 2
    girdle_r_m: float = 0.055
    midline_band_m: float = 0.10
    girdle_inset_m: float = 0.05
    max_below_m: float = 0.72
    """No arm reaches lower than this below the shoulder line (a hanging hand's end is about 0.66 m
    below it; the knees about 0.9 m): the legs below are no limb piece."""
    chain_gap_m: float = 0.10
    chain_max: int = 2
    complete_m: float = 0.50
    """A path whose end is this far from the shoulder in the image is a whole arm (0.56-0.65 m
    from shoulder to the hand's end in the clips): no piece is joined on beyond it."""
    ahead_m: float = 0.05
    attach_m: float = 0.12
    attach_far_m: float = 0.25
    """A shoulder with no piece within ``attach_m`` takes the largest piece within this that lies on
    its side, outside half the shoulder's distance from the midline (an arm hanging against the body:
    the torso blob took its upper part)."""
    min_arm_m: float = 0.15
    hand_back_m: float = 0.09
    bend_min_m: float = 0.03
    bend_range: tuple[float, float] = (0.3, 0.8)
    """The bend is looked for only this far along the path (fractions of its length): the kink
    from the shoulder joint to a limb piece that starts lower down is no elbow."""
    upper_ratio: float = 0.54
    front_m: float = 0.15
    front_min_area_m2: float = 0.0015
    tip_band_m: float = 0.03
    wrist_band_m: tuple[float, float] = (0.07, 0.12)
    hand_r_m: float = 0.035
    limb_depth_m: float = 0.04
    surface_half_px: int = 2
    surface_pct: float = 20.0
    """A path pixel's depth: this percentile of the silhouette's returns in a (2 half + 1)² window
    (flying pixels lie behind the limb)."""
    upper_to_span: float = 0.30 / 0.38
    fore_to_span: float = 0.26 / 0.38
    consistent_m: float = 0.12
    reach_to_span: float = 0.75 / 0.38
    min_reach_m: float = 0.66
    """Arm-length prior: the hand's end is at most ``max(min_reach_m, reach_to_span * span)`` from
    its shoulder (upper arm + forearm + hand of an average adult, 0.30 + 0.26 + 0.09 m, with slack,
    over a 0.38 m shoulder span; at least ``min_reach_m``, as skeletons with narrow shoulders, such
    as the Bandai clips' 0.20 m, have 0.47 m arms). A closest-point candidate farther from both
    shoulders (a foot stepped forward, a knee) is no hand; a skeleton path is cut there (it ran on
    into a leg)."""


@dataclass(frozen=True)
class Arm:
    """One arm's estimate: optical-frame points or None, confidences, and what found the hand."""

    wrist: np.ndarray | None = None
    elbow: np.ndarray | None = None
    wrist_conf: float = 0.0
    elbow_conf: float = 0.0
    source: str = ""
    """``"skeleton"`` (an endpoint), ``"closest"`` (nearest to the camera) or "" (not found)."""


@dataclass(frozen=True)
class SkeletonArm:
    """A limb piece's longest skeleton path from the shoulder, lifted to 3-D (root first)."""

    points: np.ndarray
    wrist_index: int
    wrist: np.ndarray


# ---------------------------------------------------------------- skeleton endpoints


def longest_path(skel: np.ndarray, root: tuple[int, int]) -> list[tuple[int, int]]:
    """Pixels (v, u) of the skeleton path from ``root`` to the skeleton pixel farthest along it (BFS)."""
    parent: dict[tuple[int, int], tuple[int, int] | None] = {root: None}
    queue = deque([root])
    last = root
    h, w = skel.shape
    while queue:
        last = queue.popleft()
        v, u = last
        for dv, du in _NEIGHBOURS:
            q = (v + dv, u + du)
            if 0 <= q[0] < h and 0 <= q[1] < w and skel[q] and q not in parent:
                parent[q] = last
                queue.append(q)
    path = []
    node: tuple[int, int] | None = last
    while node is not None:
        path.append(node)
        node = parent[node]
    return path[::-1]


def arc_lengths(points: np.ndarray) -> np.ndarray:
    """Cumulative length along a polyline (N, 3), starting at 0."""
    if len(points) < 2:
        return np.zeros(len(points))
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def surface_z(pix: np.ndarray, depth: np.ndarray, mask: np.ndarray, half: int, q: float) -> np.ndarray:
    """Per pixel (N, 2) as (v, u): the ``q``-th percentile depth of the silhouette's returns in the
    (2 half + 1)² window around it, 0 where it has none. Flying pixels at a limb's edges (and at a
    thin arm's tip) lie *behind* the surface, mixed with the room, never in front: a low percentile
    reads the limb's own surface."""
    h, w = depth.shape
    off = np.arange(-half, half + 1)
    vv = np.clip(pix[:, 0, None, None] + off[None, :, None], 0, h - 1)
    uu = np.clip(pix[:, 1, None, None] + off[None, None, :], 0, w - 1)
    z = depth[vv, uu].reshape(len(pix), -1)
    z = np.sort(np.where(mask[vv, uu].reshape(len(pix), -1) & (z > 0), z, np.inf), axis=1)
    count = np.isfinite(z).sum(axis=1)
    pick = z[np.arange(len(pix)), np.floor(q / 100.0 * np.maximum(count - 1, 0)).astype(int)]
    return np.where(count > 0, pick, 0.0)


def lift_pixels(pix: np.ndarray, depth: np.ndarray, intr: Intrinsics, behind: float) -> np.ndarray:
    """Pixels (N, 2) as (v, u) -> optical-frame points (N, 3) ``behind`` m behind the surface;
    pixels without a return are dropped."""
    z = depth[pix[:, 0], pix[:, 1]]
    keep = z > 0
    return intr.back_project(pix[keep, 1], pix[keep, 0], z[keep] + behind)


def limb_pieces(mask: np.ndarray, torso: Torso, cfg: ArmConfig) -> tuple[int, np.ndarray]:
    """Connected pieces of the silhouette outside the dilated torso and head blobs, outside a band
    of ``midline_band_m`` about the midline and outside the strip above the shoulders between them
    (the neck and the shoulders' tops, which would join the two arms) — both only up to the top of
    the head (a hand raised over the head is kept) —, and above ``max_below_m`` under the shoulders
    (the legs): (count, labels)."""
    m = cfg.core_margin_px
    grown = cv2.dilate(torso.core.astype(np.uint8), np.ones((2 * m + 1, 2 * m + 1), np.uint8)).astype(bool)
    rest = mask & ~grown
    half = cfg.midline_band_m * torso.scale
    above = max(int(torso.head_top_v) - 1, 0)  # above the head: only raised arms, nothing to part
    rest[above:, max(int(np.floor(torso.midline_u - half)), 0):max(int(np.ceil(torso.midline_u + half)) + 1, 0)] = False
    (ul, vl), (ur, _) = torso.shoulder_px
    inset = cfg.girdle_inset_m * torso.scale
    v_top = int(np.ceil(vl + cfg.girdle_r_m * torso.scale))
    u0, u1 = int(np.floor(ul + inset)), int(np.ceil(ur - inset)) + 1
    if u1 > u0 and v_top > above:
        rest[above:v_top, max(u0, 0):max(u1, 0)] = False
    rest[max(int(vl + cfg.max_below_m * torso.scale), 0):, :] = False
    n, labels = cv2.connectedComponents(rest.astype(np.uint8), connectivity=8)
    return n, labels


def near_pixel(labels: np.ndarray, n: int, px: tuple[float, float], radius_px: float) -> set[int]:
    """Labels (> 0) of pieces with a pixel within ``radius_px`` of ``px`` = (u, v)."""
    h, w = labels.shape
    r = int(np.ceil(radius_px))
    u0, v0 = int(round(px[0])), int(round(px[1]))
    vs, us = np.mgrid[max(v0 - r, 0):min(v0 + r + 1, h), max(u0 - r, 0):min(u0 + r + 1, w)]
    inside = (us - px[0]) ** 2 + (vs - px[1]) ** 2 <= radius_px ** 2
    found = labels[vs[inside], us[inside]]
    return {int(k) for k in np.unique(found) if 0 < k < n}


def attached(labels: np.ndarray, n: int, torso: Torso, cfg: ArmConfig) -> list[set[int]]:
    """Per shoulder (image left, right), the labels of the pieces that reach it: within ``attach_m``,
    else (none of its own) those within ``attach_far_m`` lying on its side of the body."""
    s = torso.scale
    near = [near_pixel(labels, n, px, cfg.attach_m * s) for px in torso.shoulder_px]
    for side in (0, 1):
        if near[side] - near[1 - side]:
            continue
        px = torso.shoulder_px[side]
        sign, offset = (-1.0, 1.0)[side], 0.5 * abs(px[0] - torso.midline_u)
        far = near_pixel(labels, n, px, cfg.attach_far_m * s) - near[1 - side]
        outside = {k for k in far if sign * (float(np.median(np.nonzero(labels == k)[1])) - torso.midline_u) >= offset}
        near[side] = near[side] | outside
    return near


def skeleton_path(piece: np.ndarray, shoulder_px: tuple[float, float]) -> np.ndarray | None:
    """Pixels (N, 2) as (v, u) of the piece's longest skeleton path from the skeleton pixel nearest
    the shoulder (None when the skeleton is a dot)."""
    vs, us = np.nonzero(piece)
    v0, v1, u0, u1 = vs.min(), vs.max() + 1, us.min(), us.max() + 1
    skel = skeletonize(piece[v0:v1, u0:u1])
    sv, su = np.nonzero(skel)
    if sv.size < 3:
        return None
    nearest = int(np.argmin((su + u0 - shoulder_px[0]) ** 2 + (sv + v0 - shoulder_px[1]) ** 2))
    return np.array(longest_path(skel, (int(sv[nearest]), int(su[nearest])))) + np.array([v0, u0])


def arm_piece(labels: np.ndarray, n: int, side: int, near: list[set[int]], torso: Torso,
              cfg: ArmConfig) -> tuple[np.ndarray, np.ndarray] | None:
    """The limb region of the arm on image ``side`` and its skeleton path, or None.

    Starts with the largest piece near this shoulder (and not the other); where the arm touched
    the torso the opening took a stretch of it, so pieces within ``chain_gap_m`` of the path's end
    are joined on (a 3-px bridge), up to ``chain_max`` times."""
    mine = near[side] - near[1 - side]
    if not mine:
        return None
    areas = {k: int((labels == k).sum()) for k in mine}
    used = {max(areas, key=areas.get)}
    piece = labels == next(iter(used))
    path = skeleton_path(piece, torso.shoulder_px[side])
    sh = torso.shoulder_px[side]
    for _ in range(cfg.chain_max):
        if path is None:
            return None
        tip = (float(path[-1, 1]), float(path[-1, 0]))
        if np.hypot(tip[0] - sh[0], tip[1] - sh[1]) >= cfg.complete_m * torso.scale:
            break  # a whole arm already: what lies beyond its hand (a thigh) is not joined on
        nxt = near_pixel(labels, n, tip, cfg.chain_gap_m * torso.scale) - used - near[1 - side]
        if not nxt:
            break
        k = max(nxt, key=lambda j: int((labels == j).sum()))
        used.add(k)
        other = np.argwhere(labels == k)
        q = other[int(np.argmin(((other - path[-1]) ** 2).sum(axis=1)))]
        bridge = np.zeros(piece.shape, np.uint8)
        cv2.line(bridge, (int(path[-1, 1]), int(path[-1, 0])), (int(q[1]), int(q[0])), 1, 3)
        piece = piece | (labels == k) | bridge.astype(bool)
        path = skeleton_path(piece, torso.shoulder_px[side])
    return (piece, path) if path is not None else None


def skeleton_arm(path: np.ndarray, mask: np.ndarray, shoulder: np.ndarray, depth: np.ndarray, intr: Intrinsics,
                 cfg: ArmConfig, reach_m: float = np.inf) -> SkeletonArm | None:
    """The arm's path lifted to 3-D from the shoulder (its pixels on the silhouette; a bridge
    has none), cut where it first gets farther than ``reach_m`` from the shoulder (the arm-length
    prior), with its wrist ``hand_back_m`` before the end; None when shorter than ``min_arm_m``
    plus that."""
    on = path[mask[path[:, 0], path[:, 1]]]
    z = surface_z(on, depth, mask, cfg.surface_half_px, cfg.surface_pct)
    keep = z > 0
    pts = intr.back_project(on[keep, 1], on[keep, 0], z[keep] + cfg.limb_depth_m)
    if len(pts) < 3:
        return None
    pts = np.vstack([shoulder, pts])
    far = np.flatnonzero(np.linalg.norm(pts - shoulder, axis=1) > reach_m)
    if far.size:  # the path ran on past the hand (into a leg, along the body): the arm ends at its reach
        pts = pts[: max(int(far[0]), 1)]
    arc = arc_lengths(pts)
    if arc[-1] < cfg.min_arm_m + cfg.hand_back_m:
        return None
    k = int(np.searchsorted(arc, arc[-1] - cfg.hand_back_m))
    return SkeletonArm(pts, k, pts[k])


def elbow_on_path(points: np.ndarray, wrist_index: int, cfg: ArmConfig) -> tuple[np.ndarray, float]:
    """Elbow on the polyline shoulder -> wrist: the bend (farthest from the chord), or the
    ``upper_ratio`` point of a straight arm; with a confidence."""
    seg = points[: wrist_index + 1]
    a, b = seg[0], seg[-1]
    chord = b - a
    length = float(np.linalg.norm(chord))
    if length < 1e-6 or len(seg) < 3:
        return seg[len(seg) // 2], 0.3
    rel = seg - a
    t = rel @ chord / length
    dev = np.linalg.norm(rel - np.outer(t / length, chord), axis=1)
    arc = arc_lengths(seg)
    lo, hi = cfg.bend_range
    dev[(arc < lo * arc[-1]) | (arc > hi * arc[-1])] = 0.0  # an elbow is mid-arm, not the path's start
    k = int(np.argmax(dev))
    if dev[k] >= cfg.bend_min_m:
        return seg[k], 0.8
    return seg[int(np.searchsorted(arc, cfg.upper_ratio * arc[-1]))], 0.6


# ---------------------------------------------------------------- closest to the camera


@dataclass(frozen=True)
class FrontHand:
    """A hand found as a blob nearer than the torso: its wrist (3,) and the blob's 3-D points."""

    wrist: np.ndarray
    points: np.ndarray


def front_hand(blob: np.ndarray, depth: np.ndarray, intr: Intrinsics, shoulder_mid: np.ndarray,
               cfg: ArmConfig) -> FrontHand | None:
    """The wrist of a hand blob: its nearest pixels are the hand's end; the wrist is the mean of the
    blob points ``wrist_band_m`` from it (else ``hand_back_m`` towards the shoulders)."""
    vs, us = np.nonzero(blob)
    z = depth[vs, us]
    keep = z > 0
    vs, us, z = vs[keep], us[keep], z[keep]
    if z.size == 0:
        return None
    tip_sel = z <= np.percentile(z, 2) + cfg.tip_band_m
    tip = intr.back_project(us[tip_sel].mean(), vs[tip_sel].mean(), z[tip_sel].mean() + cfg.hand_r_m)
    pts = intr.back_project(us, vs, z + cfg.limb_depth_m)
    d = np.linalg.norm(pts - tip, axis=1)
    band = (d >= cfg.wrist_band_m[0]) & (d <= cfg.wrist_band_m[1])
    if band.sum() >= 3:
        wrist = pts[band].mean(axis=0)
    else:
        to_body = shoulder_mid - tip
        wrist = tip + cfg.hand_back_m * to_body / max(float(np.linalg.norm(to_body)), 1e-6)
    return FrontHand(wrist, pts)


def front_blobs(mask: np.ndarray, depth: np.ndarray, torso: Torso, cfg: ArmConfig) -> list[np.ndarray]:
    """Silhouette blobs at least ``front_m`` nearer than the torso (big enough for a hand) and above
    ``max_below_m`` under the shoulders (no foot or knee); one straddling the midline alone is split
    there (two hands together)."""
    front = mask & (depth > 0) & (depth < torso.torso_z - cfg.front_m)
    front[max(int(torso.shoulder_px[0][1] + cfg.max_below_m * torso.scale), 0):, :] = False
    front = front.astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(front, connectivity=8)
    min_area = cfg.front_min_area_m2 * torso.scale ** 2
    out = [labels == k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= min_area]
    if len(out) == 1:
        blob = out[0]
        cols = np.nonzero(blob)[1]
        m, gap = torso.midline_u, 0.04 * torso.scale
        if (cols < m - gap).any() and (cols > m + gap).any():
            left = blob.copy()
            left[:, int(round(m)):] = False
            right = blob & ~left
            halves = [b for b in (left, right) if b.sum() >= min_area / 2]
            if len(halves) == 2:
                return halves
    return out


def assign_two(cands: list[np.ndarray], anchors: tuple[np.ndarray, np.ndarray]) -> list[int | None]:
    """For each anchor (shoulder), the index of its candidate point (at most one each, nearest overall)."""
    if not cands:
        return [None, None]
    d = np.array([[float(np.linalg.norm(c - a)) for a in anchors] for c in cands])
    if len(cands) == 1:
        k = int(np.argmin(d[0]))
        return [0 if k == 0 else None, 0 if k == 1 else None]
    best, best_cost = (None, None), np.inf
    for i in range(len(cands)):
        for j in range(len(cands)):
            if i != j and d[i, 0] + d[j, 1] < best_cost:
                best, best_cost = (i, j), d[i, 0] + d[j, 1]
    return list(best)


def elbow_by_lengths(points: np.ndarray, shoulder: np.ndarray, wrist: np.ndarray, upper: float,
                     fore: float) -> np.ndarray | None:
    """The point whose distances to shoulder and wrist best match the upper arm and forearm lengths."""
    if len(points) == 0:
        return None
    cost = np.abs(np.linalg.norm(points - shoulder, axis=1) - upper) + np.abs(np.linalg.norm(points - wrist, axis=1) - fore)
    return points[int(np.argmin(cost))]


# ---------------------------------------------------------------- both arms


def find_arms(mask: np.ndarray, depth: np.ndarray, intr: Intrinsics, torso: Torso,
              cfg: ArmConfig = ArmConfig()) -> tuple[Arm, Arm]:
    """The (image left, image right) arms: skeleton endpoints, then closest-point hands in front."""
    s = torso.scale
    n, labels = limb_pieces(mask, torso, cfg)
    near = attached(labels, n, torso, cfg)
    span = float(np.linalg.norm(torso.shoulders[1] - torso.shoulders[0]))
    reach = max(cfg.min_reach_m, cfg.reach_to_span * span)
    skel: list[SkeletonArm | None] = [None, None]
    for side in (0, 1):
        found = arm_piece(labels, n, side, near, torso, cfg)
        if found is not None:
            skel[side] = skeleton_arm(found[1], mask, torso.shoulders[side], depth, intr, cfg, reach)
    shoulder_mid = 0.5 * (torso.shoulders[0] + torso.shoulders[1])
    fronts = [f for f in (front_hand(b, depth, intr, shoulder_mid, cfg) for b in front_blobs(mask, depth, torso, cfg))
              if f is not None and min(float(np.linalg.norm(f.wrist - sh)) for sh in torso.shoulders) <= reach]
    pick = assign_two([f.wrist for f in fronts], torso.shoulders)
    ahead = np.argwhere((mask & (depth > 0) & (depth < torso.torso_z - cfg.ahead_m))[::2, ::2]) * 2
    ahead_pts = lift_pixels(ahead, depth, intr, cfg.limb_depth_m)
    arms = []
    for side in (0, 1):
        sk, k = skel[side], pick[side]
        if k is not None:
            f = fronts[k]
            if sk is not None and np.linalg.norm(sk.wrist - f.wrist) < cfg.consistent_m:
                elbow, econf = elbow_on_path(sk.points, sk.wrist_index, cfg)
            else:
                pool = np.vstack([f.points, ahead_pts] + ([] if sk is None else [sk.points]))
                elbow = elbow_by_lengths(pool, torso.shoulders[side], f.wrist,
                                         cfg.upper_to_span * span, cfg.fore_to_span * span)
                econf = 0.4 if elbow is not None else 0.0
            arms.append(Arm(f.wrist, elbow, 0.8, econf, "closest"))
        elif sk is not None:
            elbow, econf = elbow_on_path(sk.points, sk.wrist_index, cfg)
            arms.append(Arm(sk.wrist, elbow, 0.9, econf, "skeleton"))
        else:
            arms.append(Arm())
    return arms[0], arms[1]
