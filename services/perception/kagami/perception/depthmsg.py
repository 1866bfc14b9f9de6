"""Simulated depth frames as bus messages (paper Section III's sensor side).

A :class:`~kagami.perception.depthsim.DepthFrame` becomes a ``DepthImage`` (``sensor/depth``: the
pixels and the pinhole intrinsics) and a ``BodyKeypoints`` of its ground truth
(``sensor/depth/truth``: the nine descriptors in the same camera's optical frame, x right, y down,
z forward), both under one header so a scorer pairs them by ``seq``. Pure: no Zenoh.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np

from kagami.protocol import HUMAN_KEYPOINTS, BodyKeypoints, DepthImage, Header

from .depthframe import CameraFrame

if TYPE_CHECKING:
    from .depthsim import DepthFrame

MM_PER_M = 1000.0
UINT16_MAX_MM = 65535


def depth_pixels(depth_m: np.ndarray, encoding: Literal["16UC1", "32FC1"]) -> np.ndarray:
    """The float32 metres of a frame (0 = no return) in a wire pixel encoding: ``16UC1`` rounds to
    millimetres (0 stays no return; beyond 65.535 m saturates), ``32FC1`` keeps metres."""
    if encoding == "32FC1":
        return np.ascontiguousarray(depth_m, dtype="<f4")
    return np.clip(np.round(depth_m * MM_PER_M), 0, UINT16_MAX_MM).astype("<u2")


def depth_image(frame: DepthFrame, header: Header, encoding: Literal["16UC1", "32FC1"] = "16UC1",
                camera_frame: str = "depth_camera") -> DepthImage:
    """The frame's pixels and intrinsics as a ``DepthImage``."""
    k = frame.intrinsics
    return DepthImage.from_array(header, depth_pixels(frame.depth, encoding), fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy,
                                 frame=camera_frame)


def truth_keypoints(frame: DepthFrame, header: Header, camera_frame: str = "depth_camera") -> BodyKeypoints:
    """The frame's ground-truth descriptors, in the camera's optical frame, confidence 1."""
    return BodyKeypoints(header=header, names=list(frame.names), points=frame.keypoints_cam.tolist(),
                         confidence=[1.0] * len(frame.names), frame=camera_frame)


def camera_messages(frame: CameraFrame, header: Header) -> tuple[DepthImage, BodyKeypoints | None]:
    """A depth source's frame as its ``DepthImage`` and, for the simulator, the ground truth
    ``BodyKeypoints`` (nine descriptors, optical frame, confidence 1) under the same header."""
    k = frame.intrinsics
    image = DepthImage.from_array(header, frame.pixels, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy)
    if frame.truth_cam is None:
        return image, None
    return image, BodyKeypoints(header=header, names=list(HUMAN_KEYPOINTS), points=frame.truth_cam.tolist(),
                                confidence=[1.0] * len(HUMAN_KEYPOINTS), frame=image.frame)
