"""Offscreen rendering of the simulation (RGB and depth), headless, for later perception work.

Needs an OpenGL backend without a display: ``MUJOCO_GL=egl`` (software Mesa works) or ``osmesa``.
Importing this module before MuJoCo sets ``MUJOCO_GL=egl`` when it is unset (MuJoCo reads the
variable once, at import). Views: ``overview`` (a fixed
free camera looking at the robot and the table from the front-left) and ``head`` (from the
robot's head link, looking forward; the URDF's head frame is used when the profile names one).
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # read by mujoco at import: effective if imported first

import mujoco  # noqa: E402
import numpy as np

from .model import SimModel


@dataclass(frozen=True)
class Frame:
    """One rendered frame: RGB (H, W, 3) uint8 and depth (H, W) float32 in metres."""

    rgb: np.ndarray
    depth: np.ndarray


VIEWS = ("overview", "head")
HEAD_OFFSET = 0.12
"""m in front of the head link's origin (out of its collision mesh)."""
HEAD_PITCH_DEG = 50.0
"""The head view looks this much below the head's forward axis (at the hands and the table)."""


def _camera(sim: SimModel, data: mujoco.MjData, view: str) -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    if view == "overview":
        cam.lookat[:] = [0.3, 0.0, -0.2]
        cam.distance, cam.azimuth, cam.elevation = 2.0, 200.0, -25.0
        return cam
    if view == "head":
        head = next((n for n in ("rgbd_link", "head_2_link", "head_link") if
                     mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, n) >= 0), None)
        if head is None:
            raise ValueError("this robot has no head link to render from")
        bid = sim.model.body(head).id
        rot = data.xmat[bid].reshape(3, 3)
        forward, up = rot[:, 0], rot[:, 2]
        pitch = np.radians(HEAD_PITCH_DEG)
        look = np.cos(pitch) * forward - np.sin(pitch) * up
        eye = data.xpos[bid] + HEAD_OFFSET * forward  # just in front of the head geometry
        cam.distance = 0.5
        cam.lookat[:] = eye + cam.distance * look
        cam.azimuth = float(np.degrees(np.arctan2(look[1], look[0])))
        cam.elevation = float(np.degrees(np.arcsin(np.clip(look[2], -1, 1))))
        return cam
    raise ValueError(f"unknown view {view!r}; views: {', '.join(VIEWS)}")


class Camera:
    """A reusable offscreen renderer of one size (creating one costs about half a second)."""

    def __init__(self, sim: SimModel, width: int = 320, height: int = 240) -> None:
        if not (16 <= width <= 4096 and 16 <= height <= 4096):
            raise ValueError("image size must be within 16..4096 pixels")
        self.sim = sim
        self.renderer = mujoco.Renderer(sim.model, height, width)

    def render(self, data: mujoco.MjData, view: str = "overview") -> Frame:
        cam = _camera(self.sim, data, view)
        self.renderer.update_scene(data, camera=cam)
        rgb = self.renderer.render().copy()
        self.renderer.enable_depth_rendering()
        self.renderer.update_scene(data, camera=cam)
        depth = self.renderer.render().astype(np.float32)
        self.renderer.disable_depth_rendering()
        return Frame(rgb, depth)

    def close(self) -> None:
        self.renderer.close()


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as PNG (standard library only)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 image, got {rgb.shape} {rgb.dtype}")
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    Path(path).write_bytes(png)
