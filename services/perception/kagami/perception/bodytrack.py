"""Tracking the detected body over time: left and right kept consistent (paper Section III).

A single frame names the hands by the side of the image they are on (:mod:`.bodydetect`), which
is wrong while the hands are crossed. :class:`BodyTracker` carries each wrist's last two
positions and **predicts** where it is now (constant velocity, ``p̂ = p₁ + (t - t₁) v``,
``v = (p₁ - p₀) / (t₁ - t₀)`` capped at ``max_speed_mps``; the last position when only one is
known or the two are more than ``memory_s`` apart). Each new detection's wrists (with their
elbows) are exchanged when the exchanged labelling is nearer to the predictions by more than
``swap_margin_m`` in total, so hands crossing at one height are told apart by their motion; a
single hand found goes to the side whose prediction it is nearer to (by ``swap_margin_m``). A
wrist farther than ``jump_slack_m + max_speed_mps · Δt`` from its prediction (temporal gating)
keeps its place but has its confidence scaled by ``jump_conf`` (and no velocity is taken across
the jump). Positions older than
``memory_s`` are forgotten (the side rule applies again). Nothing is filled in: a keypoint not
found stays not found.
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
        self._prev: dict[int, tuple[np.ndarray, float]] = {}
        self.swaps = 0
        """Frames in which the tracker exchanged the detector's left and right."""

    def predict(self, k: int, t: float) -> np.ndarray | None:
        """Where wrist ``k`` is expected at ``t`` (None when not seen within ``memory_s``)."""
        last = self._last.get(k)
        if last is None or t - last[1] > self.cfg.memory_s:
            return None
        prev = self._prev.get(k)
        if prev is None or not 0 < last[1] - prev[1] <= self.cfg.memory_s:
            return last[0]
        v = (last[0] - prev[0]) / (last[1] - prev[1])
        speed = float(np.linalg.norm(v))
        if speed > self.cfg.max_speed_mps:
            v = v * (self.cfg.max_speed_mps / speed)
        return last[0] + v * max(t - last[1], 0.0)

    def _should_swap(self, det: BodyDetection, t: float) -> bool:
        pl, pr = self.predict(_LW, t), self.predict(_RW, t)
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
            pred, jumped = self.predict(k, t), False
            if pred is not None:
                reach = self.cfg.max_speed_mps * max(t - self._last[k][1], 0.0) + self.cfg.jump_slack_m
                jumped = bool(np.linalg.norm(det.points[k] - pred) > reach)
                if jumped:
                    conf[k] *= self.cfg.jump_conf
            if k in self._last and not jumped:
                self._prev[k] = self._last[k]
            else:
                self._prev.pop(k, None)  # no velocity across a jump
            self._last[k] = (det.points[k].copy(), t)
        return replace(det, confidence=conf)
