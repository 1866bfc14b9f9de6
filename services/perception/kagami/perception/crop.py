"""Cropping a frame to the demonstrator's bounding box (the detector's later steps work on the crop).

Everything after segmentation (blob opening, connected components, skeletonization, closest-point
blobs) looks only at the silhouette, so it runs on the silhouette's bounding box grown by
``margin`` pixels: a quarter to a sixth of the frame for a person at 2–3 m. The crop's intrinsics
are the frame's with the principal point shifted, ``(cx - u0, cy - v0)``: a pixel (u, v) of the
crop is the frame's (u + u0, v + v0) and back-projects to the same 3-D point, so nothing
downstream changes. The margin must exceed the largest structuring element used on the crop
(OpenCV's erosion treats pixels beyond the border as set, so a silhouette touching the border of
a tight crop would not erode there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pinhole import Intrinsics


@dataclass(frozen=True)
class Crop:
    """A window ``[v0:v1, u0:u1]`` of the frame and its intrinsics."""

    u0: int
    v0: int
    u1: int
    v1: int
    intrinsics: Intrinsics

    def take(self, image: np.ndarray) -> np.ndarray:
        """The window of a frame-sized image (a view)."""
        return image[self.v0:self.v1, self.u0:self.u1]


def crop_to(mask: np.ndarray, intr: Intrinsics, margin: int) -> Crop:
    """The bounding box of ``mask`` (non-empty) grown by ``margin`` pixels, clipped to the frame."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    v0, v1 = max(int(rows[0]) - margin, 0), min(int(rows[-1]) + margin + 1, h)
    u0, u1 = max(int(cols[0]) - margin, 0), min(int(cols[-1]) + margin + 1, w)
    return Crop(u0, v0, u1, v1, Intrinsics(u1 - u0, v1 - v0, intr.fx, intr.fy, intr.cx - u0, intr.cy - v0))
