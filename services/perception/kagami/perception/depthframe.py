"""One frame of a depth source (paper Section III's sensor), before it becomes a ``DepthImage``. Pure."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pinhole import Intrinsics


@dataclass(frozen=True)
class CameraFrame:
    """One frame of a source: (H, W) pixels (uint16 millimetres or float32 metres, 0 = no return),
    the intrinsics, the source's time ``t`` (s) and, for the simulator, the ground truth (9, 3) in
    the optical frame."""

    pixels: np.ndarray
    intrinsics: Intrinsics
    t: float
    truth_cam: np.ndarray | None = None
