"""Tracking the detected body over time: left and right kept consistent (paper Section III).

A single frame names the hands by the side of the image they are on (:mod:`.bodydetect`), which
is wrong while the hands are crossed. :class:`BodyTracker` carries the last positions: each new
detection's wrists (with their elbows) are exchanged when the exchanged labelling is nearer to
the last known positions by more than ``swap_margin_m`` in total; a single hand found goes to the
side whose last wrist it is nearer to (by ``swap_margin_m``). A wrist that moved farther than
``max_speed_mps`` allows since it was last seen keeps its place but has its confidence scaled by
``jump_conf``. Last positions older than ``memory_s`` are forgotten (the side rule applies again).
Nothing is predicted or filled in: a keypoint not found stays not found.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .bodydetect import INDEX, BodyDetection

_LW, _RW, _LE, _RE = INDEX["left_wrist"], INDEX["right_wrist"], INDEX["left_elbow"], INDEX["right_elbow"]


@dataclass(frozen=True)
class TrackConfig:
    swap_margin_m: float = 0.08
    max_speed_mps: float = 5.0
    jump_slack_m: float = 0.15
    jump_conf: float = 0.5
    memory_s: float = 1.0


def swapped(det: BodyDetection) -> BodyDetection:
    """The detection with left and right wrists and elbows (and hand sources) exchanged."""
    order = np.arange(len(det.names))
    order[[_LW, _RW, _LE, _RE]] = [_RW, _LW, _RE, _LE]
    return replace(det, points=det.points[order], confidence=det.confidence[order],
                   hand_source=(det.hand_source[1], det.hand_source[0]))


class BodyTracker:
    """Keeps the wrists' left/right labels consistent from frame to frame (see the module doc)."""

    def __init__(self, cfg: TrackConfig = TrackConfig()) -> None:
        self.cfg = cfg
        self._last: dict[int, tuple[np.ndarray, float]] = {}
        self.swaps = 0
        """Frames in which the tracker exchanged the detector's left and right."""

    def _recent(self, k: int, t: float) -> np.ndarray | None:
        entry = self._last.get(k)
        if entry is None or t - entry[1] > self.cfg.memory_s:
            return None
        return entry[0]

    def _should_swap(self, det: BodyDetection, t: float) -> bool:
        pl, pr = self._recent(_LW, t), self._recent(_RW, t)
        cl, cr = det.point("left_wrist"), det.point("right_wrist")
        m = self.cfg.swap_margin_m
        if cl is not None and cr is not None and pl is not None and pr is not None:
            keep = np.linalg.norm(cl - pl) + np.linalg.norm(cr - pr)
            swap = np.linalg.norm(cl - pr) + np.linalg.norm(cr - pl)
            return bool(swap + m < keep)
        if pl is not None and pr is not None and (cl is None) != (cr is None):
            c = cl if cl is not None else cr
            to_l, to_r = float(np.linalg.norm(c - pl)), float(np.linalg.norm(c - pr))
            return bool(to_r + m < to_l) if cl is not None else bool(to_l + m < to_r)
        return False

    def update(self, det: BodyDetection, t: float) -> BodyDetection:
        """The detection at time ``t`` (seconds) with consistent sides; remembers its wrists."""
        if self._should_swap(det, t):
            det = swapped(det)
            self.swaps += 1
        conf = det.confidence.copy()
        for k in (_LW, _RW):
            if conf[k] <= 0:
                continue
            entry = self._last.get(k)
            if entry is not None and t - entry[1] <= self.cfg.memory_s:
                reach = self.cfg.max_speed_mps * max(t - entry[1], 0.0) + self.cfg.jump_slack_m
                if np.linalg.norm(det.points[k] - entry[0]) > reach:
                    conf[k] *= self.cfg.jump_conf
            self._last[k] = (det.points[k].copy(), t)
        return replace(det, confidence=conf)
