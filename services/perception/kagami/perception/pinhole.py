"""The pinhole camera of the depth path: intrinsics, the camera pose, projection and back-projection.

Paper Section III detects keypoints in a time-of-flight depth image and lifts them to 3-D with
the camera's intrinsics; this module fixes the conventions both the simulated camera and a later
detector use. Pure numpy.

Conventions
-----------
* **Optical frame** (the computer-vision one): x to the image right, y down, z forward along the
  optical axis, metres.
* **Pixels**: ``(u, v)`` = (column, row); integer values are pixel *centres* (row 0 at the top).
  A point ``(X, Y, Z)`` projects to ``u = fx X / Z + cx``, ``v = fy Y / Z + cy``.
* **Depth** is z-depth: the distance along the optical axis (``Z``), not the ray length
  ``|(X, Y, Z)|``. Back-projection: ``X = (u - cx) Z / fx``, ``Y = (v - cy) Z / fy``.
* A camera rendered by OpenGL with a symmetric frustum has its optical axis through the image
  centre, which in pixel-centre coordinates is ``cx = W/2 - 0.5``, ``cy = H/2 - 0.5``.
* :class:`CameraPose` maps world points to the optical frame: ``p_cam = R p_world + t``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a ``width`` x ``height`` image (focal lengths and centre in pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if not (self.width > 0 and self.height > 0):
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        for name in ("fx", "fy", "cx", "cy"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"intrinsic {name} must be finite")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> Intrinsics:
        """Square pixels, optical axis through the image centre, ``hfov_deg`` across the width."""
        if not 1.0 <= hfov_deg <= 170.0:
            raise ValueError(f"horizontal field of view must be within 1..170 degrees, got {hfov_deg}")
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, width / 2.0 - 0.5, height / 2.0 - 0.5)

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.width / 2.0) / self.fx))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view (what OpenGL/MuJoCo call ``fovy``)."""
        return math.degrees(2.0 * math.atan((self.height / 2.0) / self.fy))

    def project(self, points: np.ndarray) -> np.ndarray:
        """Optical-frame points (..., 3) -> pixel coordinates (..., 2) ``(u, v)`` (needs Z > 0)."""
        p = np.asarray(points, dtype=float)
        z = p[..., 2]
        return np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], axis=-1)

    def back_project(self, u: np.ndarray | float, v: np.ndarray | float, depth: np.ndarray | float) -> np.ndarray:
        """Pixels ``(u, v)`` with z-depth ``depth`` -> optical-frame points (..., 3)."""
        z = np.asarray(depth, dtype=float)
        x = (np.asarray(u, dtype=float) - self.cx) * z / self.fx
        y = (np.asarray(v, dtype=float) - self.cy) * z / self.fy
        return np.stack(np.broadcast_arrays(x, y, z), axis=-1)

    def ray_scale(self) -> np.ndarray:
        """(H, W) float32: each pixel's ray length per metre of z-depth, ``sqrt(1 + x² + y²)`` with
        ``x = (u - cx) / fx``, ``y = (v - cy) / fy`` (1 on the axis, about 1.33 in a 70° camera's corners)."""
        v, u = np.mgrid[0:self.height, 0:self.width]
        return np.sqrt(1.0 + ((u - self.cx) / self.fx) ** 2 + ((v - self.cy) / self.fy) ** 2).astype(np.float32)

    def point_cloud(self, depth: np.ndarray) -> np.ndarray:
        """Every pixel of a depth image (H, W) back-projected: (H, W, 3); no-return pixels give Z = 0."""
        if depth.shape != (self.height, self.width):
            raise ValueError(f"depth image is {depth.shape}, intrinsics are for {self.height}x{self.width}")
        v, u = np.mgrid[0:self.height, 0:self.width]
        return self.back_project(u, v, depth)


@dataclass(frozen=True)
class CameraPose:
    """Rigid transform world -> optical frame: ``p_cam = rotation @ p_world + translation``."""

    rotation: np.ndarray
    translation: np.ndarray

    @classmethod
    def looking_along_minus_x(cls, position: np.ndarray, pitch_deg: float = 0.0) -> CameraPose:
        """A camera at ``position`` looking toward world -x (z up), tilted down by ``pitch_deg``.

        The image right is world +y: facing a person who faces +x, their left is on the image right.
        """
        p = math.radians(pitch_deg)
        forward = np.array([-math.cos(p), 0.0, -math.sin(p)])
        right = np.array([0.0, 1.0, 0.0])
        down = np.cross(forward, right)
        cam_to_world = np.stack([right, down, forward], axis=1)  # columns: optical axes in world
        rot = cam_to_world.T
        return cls(rot, -rot @ np.asarray(position, dtype=float))

    @property
    def position(self) -> np.ndarray:
        """Camera centre in the world."""
        return -self.rotation.T @ self.translation

    @property
    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous world -> optical transform."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) -> optical frame."""
        return np.asarray(points, dtype=float) @ self.rotation.T + self.translation

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """Optical-frame points (..., 3) -> world."""
        return (np.asarray(points, dtype=float) - self.translation) @ self.rotation
