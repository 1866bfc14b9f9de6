"""Scoring body detections against ground truth (issue 15's measures; for ``bench/depth.py`` and
the future ``kagami depth score``).

Per frame: the 3-D error (mm) of each keypoint found, whether both hands were found, and whether
left and right are exchanged (both wrists found and the exchanged labelling fits the truth better,
``|L - R*| + |R - L*| < |L - L*| + |R - R*|``). :class:`Score` accumulates frames and reports
percentiles per group (hands = wrists, elbows, shoulders).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .bodydetect import INDEX, BodyDetection

GROUPS: dict[str, tuple[str, ...]] = {
    "hand": ("left_wrist", "right_wrist"),
    "elbow": ("left_elbow", "right_elbow"),
    "shoulder": ("left_shoulder", "right_shoulder"),
    "head": ("head",), "neck": ("neck",), "waist": ("waist",),
}


def is_swap(det: BodyDetection, truth: np.ndarray) -> bool:
    """Both wrists found and the exchanged labelling is nearer to the truth (9, 3)."""
    if not det.both_hands:
        return False
    lw, rw = det.points[INDEX["left_wrist"]], det.points[INDEX["right_wrist"]]
    tl, tr = truth[INDEX["left_wrist"]], truth[INDEX["right_wrist"]]
    keep = np.linalg.norm(lw - tl) + np.linalg.norm(rw - tr)
    return bool(np.linalg.norm(lw - tr) + np.linalg.norm(rw - tl) < keep)


@dataclass
class Score:
    """Errors of many frames (mm per group), both-hands count, swaps, detection times (ms)."""

    errors: dict[str, list[float]] = field(default_factory=lambda: {g: [] for g in GROUPS})
    frames: int = 0
    both_hands: int = 0
    swaps: int = 0
    detect_ms: list[float] = field(default_factory=list)

    def add(self, det: BodyDetection, truth: np.ndarray, ms: float | None = None) -> None:
        self.frames += 1
        self.both_hands += int(det.both_hands)
        self.swaps += int(is_swap(det, truth))
        if ms is not None:
            self.detect_ms.append(ms)
        for group, names in GROUPS.items():
            for n in names:
                k = INDEX[n]
                if det.confidence[k] > 0:
                    self.errors[group].append(1e3 * float(np.linalg.norm(det.points[k] - truth[k])))

    def pct(self, group: str, q: float) -> float:
        e = self.errors[group]
        return float(np.percentile(e, q)) if e else float("nan")

    @property
    def detected_pct(self) -> float:
        return 100.0 * self.both_hands / self.frames if self.frames else 0.0

    def line(self) -> str:
        """A human summary."""
        parts = [f"{g} p50 {self.pct(g, 50):.0f} / p95 {self.pct(g, 95):.0f} mm ({len(self.errors[g])})"
                 for g in GROUPS]
        return (f"{self.frames} frames, both hands {self.detected_pct:.1f} %, swaps {self.swaps}; "
                + "; ".join(parts))
