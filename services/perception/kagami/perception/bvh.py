"""BVH motion capture: reader, writer, forward kinematics and the human-frame descriptors.

Real motion capture replayed as the body keypoint stream of paper Section III (the paper's
"Cartesian space task points associated with pre-specified features on the human demonstrator":
head, neck, shoulders, elbows, wrists/hands, waist). Pure numpy; no OpenCV, no Zenoh.

API
---
``load_bvh(path, fps=None, scale=None) -> Clip``
    Parse a file (``parse_bvh(text)`` parses a string). ``fps`` overrides the header's frame
    time (the CMU clip's 120 fps header plays about twice too fast: use ``fps=60``); ``scale``
    overrides the unit (metres per file unit, see below).
``clip.positions() -> ndarray (F, J, 3)``
    Forward kinematics of every joint, every frame, in the file's frame and units.
``descriptor_track(clip, rate=14.0, ...) -> Track``
    Descriptor positions resampled to ``rate`` Hz in the human frame: ``track.times`` (T,),
    ``track.names`` (the 9 :data:`DESCRIPTORS`), ``track.points`` (T, 9, 3) in metres.
``keypoint_frames(clip, rate=14.0, ...) -> list[dict[str, (x, y, z)]]``
    The same as one dict per output frame (name -> position), the form the retarget tools use.
``format_bvh(clip) -> str`` / ``save_bvh(clip, path)``
    Write a clip back (used by the round-trip test and to make test clips).

Conventions handled
-------------------
* Channel order is read per joint; a joint's local rotation is the product of the elementary
  rotations in the order the channels list them (``Zrotation Yrotation Xrotation`` ->
  R = Rz @ Ry @ Rx), angles in degrees, the standard BVH rule.
* A joint with position channels uses them *instead of* its OFFSET (Bandai Namco: every joint
  has 6 channels; CMU: only the root). A joint without position channels uses its OFFSET.
* World transform: ``R_j = R_parent @ R_local``, ``p_j = p_parent + R_parent @ t_local``.
* Units: CMU files are in ASF units, 1 unit = (1/0.45) * 2.54 cm = 0.05644 m; Bandai Namco
  files are in centimetres. The skeleton kind is recognised from its joint names
  (:func:`skeleton_kind`); pass ``scale`` for any other file (default for unknown: centimetres).

Joint name -> descriptor mapping (:data:`MAPPINGS`)
--------------------------------------------------
=================  =================  =====================
descriptor         CMU joint          Bandai Namco joint
=================  =================  =====================
head               Head               Head
neck               Neck               Neck
left_shoulder      LeftArm            UpperArm_L
right_shoulder     RightArm           UpperArm_R
left_elbow         LeftForeArm        LowerArm_L
right_elbow        RightForeArm       LowerArm_R
left_wrist         LeftHand           Hand_L
right_wrist        RightHand          Hand_R
waist              Hips               Hips
=================  =================  =====================

``*_shoulder`` is the gleno-humeral joint (the upper-arm joint, not the clavicle), ``waist`` is
the pelvis centre (the hips joint, the same anatomical point in both skeletons), ``neck`` is the
base of the neck. The hip, ankle and toe joints (``left_hip``, ``left_ankle``, ``left_toe``, ...)
are mapped too; they are used to build the human frame and are not published.

Human frame (protocol ``BodyKeypoints``)
----------------------------------------
Right-handed, z up, x forward (out of the chest), y to the person's left, metres, origin on the
floor between the feet. File axes are Y up (both datasets); the conversion is
``(X, Y, Z)_file -> (Z, X, Y) * scale`` followed by a rotation about z so the person faces +x:
the left direction is the horizontal part of (left shoulder - right shoulder) + (left hip -
right hip) at the anchor frame, ``x = y × z``. The origin is the midpoint of the two ankles
projected on the floor (z = 0 is the file's floor, y = 0). ``anchor="first"`` (default) fixes
heading and origin at the clip's first frame, so a walk travels along +x; ``anchor="follow"``
keeps the heading of the first frame but moves the origin with the feet every frame (a person
"fixed to a spot", as paper Section VI assumes).

Resampling: FK runs at the clip's own rate; descriptor positions are linearly interpolated at the
output instants ``t_k = k / rate`` for ``t_k <= duration`` (``loop`` wraps time instead).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from kagami.protocol import HUMAN_KEYPOINTS

DESCRIPTORS: tuple[str, ...] = HUMAN_KEYPOINTS
"""The paper's body descriptors, named as the protocol fixes them (``HUMAN_KEYPOINTS``)."""

FRAME_POINTS: tuple[str, ...] = ("left_hip", "right_hip", "left_ankle", "right_ankle", "left_toe", "right_toe")
"""Extra mapped points used to build the human frame (not published)."""

CMU_UNIT_M = (1.0 / 0.45) * 2.54 / 100.0
"""Metres per CMU ASF unit (the CMU BVH conversion's length unit), about 0.0564 m."""

CM = 0.01

MAPPINGS: dict[str, dict[str, str]] = {
    "cmu": {
        "head": "Head", "neck": "Neck",
        "left_shoulder": "LeftArm", "right_shoulder": "RightArm",
        "left_elbow": "LeftForeArm", "right_elbow": "RightForeArm",
        "left_wrist": "LeftHand", "right_wrist": "RightHand",
        "waist": "Hips",
        "left_hip": "LeftUpLeg", "right_hip": "RightUpLeg",
        "left_ankle": "LeftFoot", "right_ankle": "RightFoot",
        "left_toe": "LeftToeBase", "right_toe": "RightToeBase",
    },
    "bandai": {
        "head": "Head", "neck": "Neck",
        "left_shoulder": "UpperArm_L", "right_shoulder": "UpperArm_R",
        "left_elbow": "LowerArm_L", "right_elbow": "LowerArm_R",
        "left_wrist": "Hand_L", "right_wrist": "Hand_R",
        "waist": "Hips",
        "left_hip": "UpperLeg_L", "right_hip": "UpperLeg_R",
        "left_ankle": "Foot_L", "right_ankle": "Foot_R",
        "left_toe": "Toes_L", "right_toe": "Toes_R",
    },
}
"""Joint name of each descriptor (and frame point) per skeleton kind."""

UNITS: dict[str, float] = {"cmu": CMU_UNIT_M, "bandai": CM}
"""Metres per file unit per skeleton kind."""

_AXES = {"X": 0, "Y": 1, "Z": 2}
_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")


class BVHError(ValueError):
    """A BVH file that cannot be read (the message says where and why)."""


@dataclass(frozen=True)
class Joint:
    """One joint of the hierarchy. ``parent`` is an index (-1 for the root); end sites have no channels."""

    name: str
    parent: int
    offset: tuple[float, float, float]
    channels: tuple[str, ...]
    end_site: bool = False


@dataclass(frozen=True)
class Clip:
    """A parsed BVH clip: hierarchy, raw channel values (F, C) and timing.

    ``scale`` is metres per file unit; ``kind`` is ``"cmu"``, ``"bandai"`` or ``"unknown"``.
    """

    joints: tuple[Joint, ...]
    motion: np.ndarray = field(repr=False)
    frame_time: float
    scale: float
    kind: str
    source: str = ""

    @property
    def n_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def duration(self) -> float:
        """Time of the last frame, seconds (frame 0 is at t = 0)."""
        return (self.n_frames - 1) * self.frame_time

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"joint {name!r} not in the clip ({', '.join(self.names)})") from None

    def positions(self) -> np.ndarray:
        """Forward kinematics: world positions (F, J, 3) of every joint, file frame and units."""
        return forward_kinematics(self.joints, self.motion)[0]


# ---------------------------------------------------------------- parsing


def _tokens(text: str) -> list[str]:
    return text.split()


def parse_bvh(text: str, *, fps: float | None = None, scale: float | None = None, source: str = "") -> Clip:
    """Parse BVH text. ``fps`` overrides the frame time; ``scale`` the metres per unit."""
    head, sep, body = text.partition("MOTION")
    if not sep:
        raise BVHError(f"{source or 'BVH'}: no MOTION section")
    joints, n_channels = _parse_hierarchy(_tokens(head), source)
    frame_time, motion = _parse_motion(body, n_channels, source)
    if fps is not None:
        if not (math.isfinite(fps) and fps > 0):
            raise BVHError(f"fps override must be a positive number, got {fps!r}")
        frame_time = 1.0 / fps
    kind = skeleton_kind(tuple(j.name for j in joints))
    if scale is None:
        scale = UNITS.get(kind, CM)
    if not (math.isfinite(scale) and scale > 0):
        raise BVHError(f"scale must be a positive number, got {scale!r}")
    return Clip(tuple(joints), motion, frame_time, float(scale), kind, source)


def load_bvh(path: str | Path, fps: float | None = None, scale: float | None = None) -> Clip:
    """Read a BVH file (raises FileNotFoundError, or BVHError when it is malformed)."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"BVH file {p} does not exist")
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except IsADirectoryError:
        raise BVHError(f"{p}: is a directory, not a BVH file") from None
    return parse_bvh(text, fps=fps, scale=scale, source=str(p))


def _expect(tokens: list[str], i: int, want: str, source: str) -> int:
    if i >= len(tokens) or tokens[i] != want:
        got = tokens[i] if i < len(tokens) else "end of file"
        raise BVHError(f"{source or 'BVH'}: expected {want!r}, got {got!r} (token {i})")
    return i + 1


def _floats(tokens: list[str], i: int, n: int, what: str, source: str) -> tuple[list[float], int]:
    try:
        vals = [float(t) for t in tokens[i:i + n]]
    except ValueError:
        raise BVHError(f"{source or 'BVH'}: {what}: not a number in {tokens[i:i + n]}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise BVHError(f"{source or 'BVH'}: {what}: expected {n} finite numbers, got {tokens[i:i + n]}")
    return vals, i + n


def _parse_hierarchy(tokens: list[str], source: str) -> tuple[list[Joint], int]:
    i = _expect(tokens, 0, "HIERARCHY", source)
    joints: list[Joint] = []
    stack: list[int] = []
    n_channels = 0
    pending: tuple[str, int, bool] | None = None
    while i < len(tokens):
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            if i + 1 >= len(tokens):
                raise BVHError(f"{source or 'BVH'}: {tok} without a name")
            if tok == "ROOT" and stack:
                raise BVHError(f"{source or 'BVH'}: ROOT inside another joint")
            pending = (tokens[i + 1], stack[-1] if stack else -1, False)
            i += 2
        elif tok == "End" and i + 1 < len(tokens) and tokens[i + 1] == "Site":
            if not stack:
                raise BVHError(f"{source or 'BVH'}: End Site outside a joint")
            pending = (joints[stack[-1]].name + "_End", stack[-1], True)
            i += 2
        elif tok == "{":
            if pending is None:
                raise BVHError(f"{source or 'BVH'}: '{{' without a joint")
            name, parent, end = pending
            pending = None
            i = _expect(tokens, i + 1, "OFFSET", source)
            off, i = _floats(tokens, i, 3, f"OFFSET of {name}", source)
            channels: tuple[str, ...] = ()
            if not end:
                i = _expect(tokens, i, "CHANNELS", source)
                try:
                    n = int(tokens[i])
                except (ValueError, IndexError):
                    raise BVHError(f"{source or 'BVH'}: CHANNELS count of {name} is not an integer") from None
                channels = tuple(tokens[i + 1:i + 1 + n])
                bad = [c for c in channels if c not in _CHANNELS]
                if len(channels) != n or bad:
                    raise BVHError(f"{source or 'BVH'}: bad CHANNELS of {name}: {channels}")
                i += 1 + n
                n_channels += n
            joints.append(Joint(name, parent, (off[0], off[1], off[2]), channels, end))
            stack.append(len(joints) - 1)
        elif tok == "}":
            if not stack:
                raise BVHError(f"{source or 'BVH'}: unbalanced '}}'")
            stack.pop()
            i += 1
        else:
            raise BVHError(f"{source or 'BVH'}: unexpected token {tok!r} in HIERARCHY")
    if stack or not joints:
        raise BVHError(f"{source or 'BVH'}: unterminated or empty HIERARCHY")
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        raise BVHError(f"{source or 'BVH'}: repeated joint names")
    return joints, n_channels


def _parse_motion(body: str, n_channels: int, source: str) -> tuple[float, np.ndarray]:
    lines = [ln.strip() for ln in body.strip().splitlines()]
    if len(lines) < 2 or not lines[0].startswith("Frames:") or not lines[1].startswith("Frame Time:"):
        raise BVHError(f"{source or 'BVH'}: MOTION must start with 'Frames:' and 'Frame Time:'")
    try:
        n_frames = int(lines[0].split(":", 1)[1])
        frame_time = float(lines[1].split(":", 1)[1])
    except ValueError:
        raise BVHError(f"{source or 'BVH'}: bad Frames/Frame Time values") from None
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise BVHError(f"{source or 'BVH'}: Frame Time must be positive, got {frame_time}")
    rows = [ln for ln in lines[2:] if ln]
    if n_frames < 1 or len(rows) < n_frames:
        raise BVHError(f"{source or 'BVH'}: header says {n_frames} frames, file has {len(rows)}")
    try:
        motion = np.array([[float(v) for v in r.split()] for r in rows[:n_frames]], dtype=float)
    except ValueError as exc:
        raise BVHError(f"{source or 'BVH'}: frame values: {exc}") from None
    if motion.ndim != 2 or motion.shape[1] != n_channels:
        widths = sorted({len(r.split()) for r in rows[:n_frames]})
        raise BVHError(f"{source or 'BVH'}: each frame needs {n_channels} values, found {widths}")
    if not np.isfinite(motion).all():
        raise BVHError(f"{source or 'BVH'}: frame values contain NaN/Inf")
    return frame_time, motion


def skeleton_kind(names: tuple[str, ...]) -> str:
    """``"cmu"``, ``"bandai"`` or ``"unknown"``: the first mapping whose joints all exist."""
    have = set(names)
    for kind, mapping in MAPPINGS.items():
        if set(mapping.values()) <= have:
            return kind
    return "unknown"


# ---------------------------------------------------------------- kinematics


def _axis_rotations(axis: str, deg: np.ndarray) -> np.ndarray:
    """Elementary rotation matrices (F, 3, 3) about ``axis`` by ``deg`` degrees."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((a.shape[0], 3, 3))
    i = _AXES[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    out[:, i, i] = 1.0
    out[:, j, j] = c
    out[:, k, k] = c
    out[:, j, k] = -s
    out[:, k, j] = s
    return out


def forward_kinematics(joints: tuple[Joint, ...], motion: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions (F, J, 3) and rotations (F, J, 3, 3) of every joint (file frame/units)."""
    n_frames = motion.shape[0]
    pos = np.zeros((n_frames, len(joints), 3))
    rot = np.zeros((n_frames, len(joints), 3, 3))
    col = 0
    for j, joint in enumerate(joints):
        local_r = np.broadcast_to(np.eye(3), (n_frames, 3, 3)).copy()
        trans = np.broadcast_to(np.asarray(joint.offset, dtype=float), (n_frames, 3)).copy()
        has_pos = False
        for ch in joint.channels:
            values = motion[:, col]
            col += 1
            if ch.endswith("position"):
                if not has_pos:
                    trans = np.zeros((n_frames, 3))
                    has_pos = True
                trans[:, _AXES[ch[0]]] = values
            else:
                local_r = local_r @ _axis_rotations(ch[0], values)
        if joint.parent < 0:
            pos[:, j] = trans
            rot[:, j] = local_r
        else:
            parent_r = rot[:, joint.parent]
            pos[:, j] = pos[:, joint.parent] + np.einsum("fab,fb->fa", parent_r, trans)
            rot[:, j] = parent_r @ local_r
    return pos, rot


# ---------------------------------------------------------------- human frame


@dataclass(frozen=True)
class Track:
    """Descriptor positions resampled to a fixed rate, human frame, metres."""

    times: np.ndarray
    names: tuple[str, ...]
    points: np.ndarray
    rate: float

    def frame(self, k: int) -> dict[str, tuple[float, float, float]]:
        """Output frame ``k`` as name -> (x, y, z)."""
        return {n: (float(p[0]), float(p[1]), float(p[2])) for n, p in zip(self.names, self.points[k])}

    def __len__(self) -> int:
        return int(self.times.shape[0])


def _resolve_mapping(clip: Clip, mapping: dict[str, str] | None) -> dict[str, str]:
    if mapping is not None:
        return mapping
    if clip.kind not in MAPPINGS:
        raise BVHError(f"{clip.source or 'BVH'}: unknown skeleton (joints {', '.join(clip.names[:8])}, ...); "
                       f"pass a joint-name mapping for {', '.join(DESCRIPTORS)}")
    return MAPPINGS[clip.kind]


def mapped_positions(clip: Clip, mapping: dict[str, str] | None = None) -> dict[str, np.ndarray]:
    """FK positions (F, 3) of every mapped point, in a z-up frame, metres (before heading/origin)."""
    m = _resolve_mapping(clip, mapping)
    world = clip.positions()
    zup = world[..., [2, 0, 1]] * clip.scale  # (X, Y, Z)_file -> (Z, X, Y): Y up becomes z up
    return {name: zup[:, clip.index(joint)] for name, joint in m.items()}


def human_frame_transform(points: dict[str, np.ndarray], frame: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (3, 3, columns = human x, y, z in z-up file axes) and origin (3,) at ``frame``.

    Left direction: horizontal part of (left_shoulder - right_shoulder) + (left_hip - right_hip).
    Origin: midpoint of the ankles, on the floor (z = 0).
    """
    left = (points["left_shoulder"][frame] - points["right_shoulder"][frame]
            + points["left_hip"][frame] - points["right_hip"][frame])
    left = np.array([left[0], left[1], 0.0])
    norm = float(np.linalg.norm(left))
    if norm < 1e-9:
        raise BVHError("cannot find the person's left: shoulders and hips coincide")
    y = left / norm
    z = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    origin = 0.5 * (points["left_ankle"][frame] + points["right_ankle"][frame])
    origin = np.array([origin[0], origin[1], 0.0])
    return np.stack([x, y, z], axis=1), origin


def human_points(clip: Clip, *, anchor: Literal["first", "follow"] = "first",
                 mapping: dict[str, str] | None = None) -> dict[str, np.ndarray]:
    """Every mapped point (F, 3) in the human frame at the clip's own frames."""
    pts = mapped_positions(clip, mapping)
    rot, origin = human_frame_transform(pts, 0)
    if anchor == "first":
        origins = np.broadcast_to(origin, (clip.n_frames, 3))
    elif anchor == "follow":
        mid = 0.5 * (pts["left_ankle"] + pts["right_ankle"])
        origins = np.stack([mid[:, 0], mid[:, 1], np.zeros(clip.n_frames)], axis=1)
    else:
        raise ValueError(f"anchor must be 'first' or 'follow', got {anchor!r}")
    return {n: (p - origins) @ rot for n, p in pts.items()}


def sample_times(duration: float, rate: float, *, loop: bool = False, n: int | None = None) -> np.ndarray:
    """Output instants k / rate: up to ``duration`` (once), or ``n`` of them wrapped (loop)."""
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a positive number, got {rate!r}")
    if loop:
        count = n if n is not None else int(math.floor(duration * rate)) + 1
        t = np.arange(count) / rate
        return np.mod(t, duration) if duration > 0 else np.zeros(count)
    count = int(math.floor(duration * rate + 1e-4)) + 1  # tolerate rounded Frame Time headers
    if n is not None:
        count = min(count, n)
    return np.arange(count) / rate


def interpolate(frames: np.ndarray, frame_time: float, times: np.ndarray) -> np.ndarray:
    """Linear interpolation of per-frame values (F, ...) at ``times`` (clamped to the clip)."""
    f = np.clip(np.asarray(times) / frame_time, 0.0, frames.shape[0] - 1)
    i0 = np.floor(f).astype(int)
    i1 = np.minimum(i0 + 1, frames.shape[0] - 1)
    w = (f - i0).reshape((-1,) + (1,) * (frames.ndim - 1))
    return frames[i0] * (1.0 - w) + frames[i1] * w


def descriptor_track(clip: Clip, rate: float = 14.0, *, anchor: Literal["first", "follow"] = "first",
                     mapping: dict[str, str] | None = None, loop: bool = False,
                     n: int | None = None, names: tuple[str, ...] = DESCRIPTORS) -> Track:
    """Descriptor positions (T, len(names), 3) at ``rate`` Hz in the human frame (metres)."""
    pts = human_points(clip, anchor=anchor, mapping=mapping)
    missing = [nm for nm in names if nm not in pts]
    if missing:
        raise BVHError(f"mapping lacks {', '.join(missing)}")
    stacked = np.stack([pts[nm] for nm in names], axis=1)
    times = sample_times(clip.duration, rate, loop=loop, n=n)
    out_t = np.arange(times.shape[0]) / rate
    return Track(out_t, tuple(names), interpolate(stacked, clip.frame_time, times), float(rate))


def keypoint_frames(clip: Clip, rate: float = 14.0, **kw) -> list[dict[str, tuple[float, float, float]]]:
    """One dict name -> (x, y, z) (human frame, metres) per output frame at ``rate`` Hz."""
    track = descriptor_track(clip, rate, **kw)
    return [track.frame(k) for k in range(len(track))]


# ---------------------------------------------------------------- writing


def format_bvh(clip: Clip) -> str:
    """BVH text of a clip (hierarchy, offsets, channels and motion as given; file units)."""
    children: dict[int, list[int]] = {}
    for j, joint in enumerate(clip.joints):
        children.setdefault(joint.parent, []).append(j)
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        joint = clip.joints[j]
        pad = "\t" * depth
        if joint.end_site:
            lines.append(f"{pad}End Site")
        else:
            lines.append(f"{pad}{'ROOT' if joint.parent < 0 else 'JOINT'} {joint.name}")
        lines.append(pad + "{")
        lines.append(pad + "\tOFFSET " + " ".join(f"{v:.6f}" for v in joint.offset))
        if not joint.end_site:
            lines.append(pad + f"\tCHANNELS {len(joint.channels)} " + " ".join(joint.channels))
        for c in children.get(j, []):
            emit(c, depth + 1)
        lines.append(pad + "}")

    for root in children.get(-1, []):
        emit(root, 0)
    lines += ["MOTION", f"Frames: {clip.n_frames}", f"Frame Time: {clip.frame_time:.8f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in clip.motion]
    return "\n".join(lines) + "\n"


def save_bvh(clip: Clip, path: str | Path) -> None:
    Path(path).write_text(format_bvh(clip), encoding="utf-8")
