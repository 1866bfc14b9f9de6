"""Scoring the depth path offline: simulated frames through the detector and tracker, against the
ground truth (``kagami depth score`` and ``bench/depth.py`` share this; issue 15's measures).

:func:`score_frames` runs :func:`~.bodydetect.detect_body` + :class:`~.bodytrack.BodyTracker` on
each frame, timing the detection by the calling thread's CPU time (one core, not distorted by a
loaded machine), and adds every frame to a :class:`~.bodyscore.Score` (and to any further ones
given, e.g. a total over several sources). :func:`accuracy_fields` is the ``key=value`` text both
BENCH lines carry; :func:`clip_line` is ``kagami depth score``'s last line.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from .bodydetect import detect_body
from .bodyscore import Score
from .bodytrack import BodyTracker
from .depthsim import DepthFrame


@dataclass
class ScoredRun:
    """A run's score and, when kept, each frame's time, detection (points, confidence) and truth."""

    score: Score
    times: list[float] = field(default_factory=list)
    points: list[np.ndarray] = field(default_factory=list)
    confidence: list[np.ndarray] = field(default_factory=list)
    truth: list[np.ndarray] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        """The kept frames as arrays (``--out X.npz``): t (N,), points and truth (N, 9, 3) in the
        optical frame, metres (NaN = not found), confidence (N, 9)."""
        return {"t": np.array(self.times), "points": np.array(self.points).reshape(-1, 9, 3),
                "confidence": np.array(self.confidence).reshape(-1, 9), "truth": np.array(self.truth).reshape(-1, 9, 3)}


def score_frames(frames: Iterable[DepthFrame], *also: Score, keep: bool = False) -> ScoredRun:
    """Detect and track every frame, score it against its truth (added to ``also`` too)."""
    run, tracker = ScoredRun(Score()), BodyTracker()
    for f in frames:
        c0 = time.thread_time()
        det = tracker.update(detect_body(f.depth, f.intrinsics), f.t)
        ms = (time.thread_time() - c0) * 1e3
        for s in (run.score, *also):
            s.add(det, f.keypoints_cam, ms)
        if keep:
            run.times.append(f.t)
            run.points.append(det.points)
            run.confidence.append(det.confidence)
            run.truth.append(f.keypoints_cam)
    return run


def detect_p50(score: Score) -> float:
    return float(np.percentile(score.detect_ms, 50)) if score.detect_ms else float("nan")


def accuracy_fields(score: Score) -> str:
    """The accuracy ``key=value`` fields: ``hand_err_mm_p50=… hand_err_mm_p95=… elbow_err_mm_p50=…
    shoulder_err_mm_p50=… detected_pct=… swaps=…``."""
    return (f"hand_err_mm_p50={score.pct('hand', 50):.0f} hand_err_mm_p95={score.pct('hand', 95):.0f} "
            f"elbow_err_mm_p50={score.pct('elbow', 50):.0f} shoulder_err_mm_p50={score.pct('shoulder', 50):.0f} "
            f"detected_pct={score.detected_pct:.1f} swaps={score.swaps}")


def clip_line(score: Score) -> str:
    """``BENCH depth-clip … detect_ms_p50=…`` (``kagami depth score``'s last line)."""
    return f"BENCH depth-clip {accuracy_fields(score)} detect_ms_p50={detect_p50(score):.2f}"
