"""A background model of the empty scene for the detector's segmentation (paper Section III).

The range gate and the floor plane (:mod:`.segment`) remove the room behind the person, but not
furniture at the person's distance: a chair touching them in the image joins their silhouette. A
depth camera that does not move sees the same static scene in every frame, so its depth per pixel
is learnt and every pixel at (or behind) it is background:

* **Learning.** The first ``learn_frames`` frames given to :meth:`BackgroundModel.update` (the
  operator steps in after them, or a recording of the empty room is given first) are kept; the
  background is their per-pixel median (pixels with a return in fewer than half of them stay
  unknown, 0). Pixels of the person's silhouette (dilated by ``guard_px``) in a learning frame
  count as no return, so a person already in view while it learns is not learnt: where they
  stood the background stays unknown (foreground) until the running median sees the scene there.
* **Running median.** After that, each frame moves every background pixel *outside the person's
  silhouette* (dilated by ``guard_px``) towards the frame by at most ``step_m`` (a running median:
  ``b += step · sign(z - b)``), so a chair moved away, or one seen beside the person once they
  step apart, is followed within ``|Δz| / step_m`` frames; pixels the person covers are not
  changed (the person never becomes background, however still they stand).
* **Foreground** (:meth:`BackgroundModel.foreground`): a pixel is the person's candidate when it
  has a return and the background there is unknown or at least ``margin_m`` farther away.

Pure numpy + OpenCV; the model is a small mutable object kept by the caller next to its
:class:`~.bodytrack.BodyTracker` (the detector itself stays a pure function:
``detect_body(depth, intr, background=model.background)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .segment import foreground


@dataclass(frozen=True)
class BackgroundConfig:
    learn_frames: int = 15
    margin_m: float = 0.10
    """A pixel this much nearer than the background is foreground (ToF noise at 3 m: about 1-2 cm,
    flying pixels aside)."""
    step_m: float = 0.005
    guard_px: int = 5


class BackgroundModel:
    """The empty scene's depth per pixel, learnt from the first frames and kept by a running median."""

    def __init__(self, cfg: BackgroundConfig = BackgroundConfig()) -> None:
        if cfg.learn_frames < 1 or cfg.margin_m <= 0 or cfg.step_m < 0 or cfg.guard_px < 0:
            raise ValueError(f"bad background settings: {cfg}")
        self.cfg = cfg
        self._learning: list[np.ndarray] = []
        self._bg: np.ndarray | None = None

    @property
    def ready(self) -> bool:
        """The first ``learn_frames`` frames have been seen."""
        return self._bg is not None

    @property
    def background(self) -> np.ndarray | None:
        """(H, W) float32 metres, 0 = unknown; None while learning."""
        return self._bg

    def update(self, depth: np.ndarray, person: np.ndarray | None = None) -> None:
        """Feed one cleaned frame (metres, 0 = no return) and the person's silhouette in it (or None).

        A frame of another size restarts learning (the camera changed)."""
        d = np.asarray(depth, dtype=np.float32)
        if self._bg is not None and self._bg.shape != d.shape or self._learning and self._learning[0].shape != d.shape:
            self._learning, self._bg = [], None
        covered = self._covered(person, d.shape)
        if self._bg is None:
            self._learning.append(d.copy() if covered is None else np.where(covered, np.float32(0), d))
            if len(self._learning) >= self.cfg.learn_frames:
                self._bg = learnt(np.stack(self._learning))
                self._learning = []
            return
        free = (d > 0) & (self._bg > 0)
        unknown = (d > 0) & (self._bg <= 0)
        if covered is not None:
            free &= ~covered
            unknown &= ~covered
        self._bg[free] += np.float32(self.cfg.step_m) * np.sign(d[free] - self._bg[free])
        self._bg[unknown] = d[unknown]

    def _covered(self, person: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray | None:
        """The person's silhouette dilated by ``guard_px`` (None: no person, or a mask of another size)."""
        if person is None or person.shape != shape or not person.any():
            return None
        g = self.cfg.guard_px
        return cv2.dilate(person.astype(np.uint8), np.ones((2 * g + 1, 2 * g + 1), np.uint8)).astype(bool)

    def foreground(self, depth: np.ndarray) -> np.ndarray:
        """(H, W) bool: pixels with a return nearer than the background by ``margin_m`` (or where it
        is unknown); every pixel with a return while still learning."""
        d = np.asarray(depth, dtype=np.float32)
        return foreground(d, self._bg, self.cfg.margin_m)


def learnt(stack: np.ndarray) -> np.ndarray:
    """Per-pixel median of the frames' returns (N, H, W) -> (H, W); 0 where fewer than half have one."""
    z = np.sort(np.where(stack > 0, stack, np.inf), axis=0)
    seen = np.isfinite(z).sum(axis=0)
    med = np.take_along_axis(z, np.maximum(seen - 1, 0)[None] // 2, axis=0)[0]
    return np.where(seen * 2 >= len(stack), med, 0.0).astype(np.float32)
