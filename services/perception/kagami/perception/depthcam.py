"""The simulated camera's exposure: MuJoCo renders a :class:`DepthScene` into a metric depth image.

Offscreen and headless: ``MUJOCO_GL=egl`` (set here when unset; the software Mesa shipped with
the wheels works). MuJoCo reads the variable once, at its first import: a process that imports
MuJoCo before this module must set ``MUJOCO_GL=egl`` itself (headless, MuJoCo's default GLFW
backend aborts the process when the renderer is created; the test suite's ``tests/conftest.py``
sets it). The image is **z-depth**: float32 metres along the
optical axis (the ``Z`` of :mod:`kagami.perception.pinhole`, what a ToF camera's driver reports
after its own ray-to-plane correction), not the length of each pixel's ray. MuJoCo's depth buffer
holds exactly that after its linearisation (``near / far`` of the perspective projection
undone); a flat wall square to the axis reads its distance in every pixel, corners included
(tested). Pixels whose ray meets nothing (at the far clipping plane) read **0 = no return**, the
convention of the whole depth path. Row 0 is the top of the image, column 0 its left.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # read by mujoco at import: effective if imported first

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from .depthscene import CAMERA_NAME, ZFAR_M, DepthScene  # noqa: E402
from .pinhole import CameraPose, Intrinsics  # noqa: E402

NO_HIT_FRACTION = 0.99
"""Depths at or beyond this fraction of the far clipping plane are rays that met nothing."""


class DepthCamera:
    """A reusable offscreen depth renderer of one scene (creating one costs about half a second)."""

    def __init__(self, scene: DepthScene) -> None:
        self.scene = scene
        self.intrinsics: Intrinsics = scene.camera.intrinsics()
        self.pose: CameraPose = scene.camera.pose()
        self._renderer = mujoco.Renderer(scene.model, self.intrinsics.height, self.intrinsics.width)
        self._renderer.enable_depth_rendering()

    def render(self) -> np.ndarray:
        """The scene as posed now: (H, W) float32 z-depth in metres, 0 where nothing was hit."""
        self._renderer.update_scene(self.scene.data, camera=CAMERA_NAME)
        depth = self._renderer.render()
        depth[depth >= NO_HIT_FRACTION * ZFAR_M] = 0.0
        return depth

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> DepthCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
