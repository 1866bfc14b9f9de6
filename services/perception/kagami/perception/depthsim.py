"""The simulated time-of-flight camera, end to end: a skeleton in, a noisy depth frame with its truth out.

Paper Section III tracks the body in a ToF depth image; this is the camera that lets the depth
path run without one (the future ``--body depth:sim:CLIP.bvh`` source and ``kagami depth score``).
Per frame: pose the body volumes around the skeleton (:mod:`.humanbody`), render the room
(:mod:`.depthscene`, :mod:`.depthcam`), add the sensor's noise (:mod:`.tofnoise`) and attach the
ground truth: the nine descriptor keypoints in the human frame (= the scene's world frame) and in
the camera's optical frame, with the transform between them, so a detector can be scored.

API
---
``DepthSimulator(camera, scene, noise, seed)``
    Owns one renderer and one seeded ``numpy.random.Generator``; ``frame(points, t)`` ->
    :class:`DepthFrame`, ``render_clean(points)`` -> depth (no noise, for timing).
``render_clip(path, fps=None, noise="default", seed=0, rate_hz=30.0, ...)``
    Iterator of :class:`DepthFrame` at ``rate_hz`` over a BVH clip (played once).
``render_synthetic(seconds, gesture="", ...)``
    The same for the procedural demonstrator (needs no data).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from . import bvh
from .depthcam import DepthCamera
from .depthscene import CameraSpec, DepthScene, SceneSpec
from .humanbody import BodyShape, Skeleton, body_volumes, clip_skeleton, synthetic_skeleton
from .pinhole import CameraPose, Intrinsics
from .tofnoise import ToFNoise, apply_noise, noise_preset


@dataclass(frozen=True)
class DepthFrame:
    """One simulated frame and its ground truth.

    ``depth``: (H, W) float32 z-depth in metres, 0 = no return. ``keypoints_world``: (9, 3) the
    descriptors (``names``) in the human frame; ``keypoints_cam``: the same in the optical frame
    (x right, y down, z forward), ``keypoints_cam = pose.to_camera(keypoints_world)``.
    """

    t: float
    depth: np.ndarray
    intrinsics: Intrinsics
    pose: CameraPose
    names: tuple[str, ...]
    keypoints_world: np.ndarray
    keypoints_cam: np.ndarray

    @property
    def keypoints_px(self) -> np.ndarray:
        """(9, 2) pixel coordinates ``(u, v)`` of the keypoints."""
        return self.intrinsics.project(self.keypoints_cam)


def resolve_noise(noise: str | ToFNoise) -> ToFNoise:
    """A preset name (``default``, ``none``) or a :class:`ToFNoise` as is."""
    return noise_preset(noise) if isinstance(noise, str) else noise


class DepthSimulator:
    """The room, the body, one renderer and the noise; reproducible for a given ``seed``."""

    def __init__(self, camera: CameraSpec = CameraSpec(), scene: SceneSpec = SceneSpec(),
                 noise: str | ToFNoise = "default", seed: int = 0, shape: BodyShape = BodyShape()) -> None:
        self.noise = resolve_noise(noise)
        self.shape = shape
        self.scene = DepthScene(camera, scene)
        self.camera = DepthCamera(self.scene)
        self.rng = np.random.default_rng(seed)
        self._ray_scale = self.camera.intrinsics.ray_scale()

    @property
    def intrinsics(self) -> Intrinsics:
        return self.camera.intrinsics

    @property
    def pose(self) -> CameraPose:
        return self.camera.pose

    def render_clean(self, points: dict[str, np.ndarray]) -> np.ndarray:
        """The noiseless depth image of the body posed on skeleton ``points``."""
        self.scene.pose(body_volumes(points, self.shape))
        return self.camera.render()

    def frame(self, points: dict[str, np.ndarray], t: float = 0.0) -> DepthFrame:
        """A noisy frame of skeleton ``points`` (name -> (3,), human frame) and its ground truth."""
        depth = apply_noise(self.render_clean(points), self.noise, self.rng, self._ray_scale)
        world = np.stack([np.asarray(points[n], dtype=float) for n in bvh.DESCRIPTORS])
        return DepthFrame(float(t), depth, self.intrinsics, self.pose, bvh.DESCRIPTORS,
                          world, self.pose.to_camera(world))

    def close(self) -> None:
        self.camera.close()

    def __enter__(self) -> DepthSimulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def render_skeleton(skeleton: Skeleton, times: np.ndarray, *, noise: str | ToFNoise = "default", seed: int = 0,
                    camera: CameraSpec = CameraSpec(), scene: SceneSpec = SceneSpec()) -> Iterator[DepthFrame]:
    """One :class:`DepthFrame` per instant of ``times`` (seconds); the renderer closes at the end."""
    with DepthSimulator(camera, scene, noise, seed) as sim:
        for t in times:
            yield sim.frame(skeleton.at(float(t)), float(t))


def frame_times(duration: float, rate_hz: float, n: int | None = None) -> np.ndarray:
    """Instants ``k / rate_hz`` up to ``duration`` (at most ``n`` of them)."""
    return bvh.sample_times(duration, rate_hz, n=n)


def render_clip(path: str | Path, fps: float | None = None, noise: str | ToFNoise = "default", seed: int = 0, *,
                rate_hz: float = 30.0, n: int | None = None, anchor: Literal["first", "follow"] = "follow",
                camera: CameraSpec = CameraSpec(), scene: SceneSpec = SceneSpec()) -> Iterator[DepthFrame]:
    """A BVH clip seen by the simulated camera at ``rate_hz`` (once; at most ``n`` frames).

    ``fps`` overrides the clip's frame rate (as ``--fps``; the CMU clip wants 60). Raises
    FileNotFoundError / :class:`~kagami.perception.bvh.BVHError` before the first frame.
    """
    skeleton = clip_skeleton(bvh.load_bvh(path, fps=fps), anchor=anchor)
    times = frame_times(skeleton.duration, rate_hz, n)
    return render_skeleton(skeleton, times, noise=resolve_noise(noise), seed=seed, camera=camera, scene=scene)


def render_synthetic(seconds: float, gesture: str = "", noise: str | ToFNoise = "default", seed: int = 0, *,
                     rate_hz: float = 30.0, camera: CameraSpec = CameraSpec(),
                     scene: SceneSpec = SceneSpec()) -> Iterator[DepthFrame]:
    """The procedural demonstrator (every gesture, or ``gesture`` repeated) for ``seconds``."""
    times = frame_times(seconds, rate_hz)
    return render_skeleton(synthetic_skeleton(gesture), times, noise=resolve_noise(noise), seed=seed,
                           camera=camera, scene=scene)
