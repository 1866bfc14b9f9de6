"""Body detector on the simulated time-of-flight camera: accuracy against the ground truth and time.

Usage: ``.venv/bin/python bench/depth.py [--frames N] [--noise default|none]``. Renders the
synthetic demonstrator through every gesture (``N`` frames spread over the whole cycle, default 60),
and, when ``../shared/data/mocap`` (or ``$KAGAMI_SHARED_DATA``) is present, the shared wave and
raise clips (``N`` frames each at 30 Hz), detects each frame (:func:`detect_body` +
:class:`BodyTracker`) and scores it against the simulator's truth (:func:`kagami.perception.depthscore.score_frames`,
the function ``kagami depth score`` uses).
Detection time is the measuring thread's CPU time (``time.thread_time``, OpenCV limited to one
thread): one core, not distorted by a loaded machine.

Per source a summary line, then the last line over all frames:
``BENCH depth detect_ms_p50=... fps=... hand_err_mm_p50=... hand_err_mm_p95=... elbow_err_mm_p50=...
shoulder_err_mm_p50=... detected_pct=... swaps=...`` (``fps`` = 1000 / detect_ms_p50;
``detected_pct`` = frames with both hands found; ``swaps`` = frames with left and right exchanged).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import cv2
import numpy as np

from kagami.perception.bodyscore import Score
from kagami.perception.depthscore import accuracy_fields, detect_p50, score_frames
from kagami.perception.depthsim import render_clip, render_synthetic
from kagami.perception.synthetic import GESTURES, Demonstrator

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("KAGAMI_SHARED_DATA", REPO.parent / "shared" / "data"))
CLIPS = (("cmu/141_16_wave_hello.bvh", 60.0), ("bandai_namco/dataset-2_wave-right-hand_normal_001.bvh", None),
         ("bandai_namco/dataset-2_raise-up-right-hand_normal_001.bvh", None))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=60, help="frames per source [default: 60]")
    ap.add_argument("--noise", default="default", choices=("default", "none"), help="ToF noise [default: default]")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    total = Score()
    cycle = Demonstrator().hold_s * len(GESTURES)
    s = score_frames(render_synthetic(cycle, noise=args.noise, rate_hz=args.frames / cycle), total).score
    print(f"synthetic (all gestures): {s.line()}")
    for rel, fps in CLIPS:
        path = DATA / "mocap" / rel
        if not path.is_file():
            print(f"{rel}: absent, skipped")
            continue
        s = score_frames(render_clip(path, fps=fps, noise=args.noise, n=args.frames), total).score
        print(f"{Path(rel).name}: {s.line()}")
    ms = total.detect_ms
    p50 = detect_p50(total)
    print(f"detect (CPU, one thread): p50 {p50:.2f} ms, p90 {np.percentile(ms, 90):.2f} ms, "
          f"p99 {np.percentile(ms, 99):.2f} ms over {len(ms)} frames")
    print(f"BENCH depth detect_ms_p50={p50:.2f} fps={1e3 / p50:.1f} {accuracy_fields(total)}")


if __name__ == "__main__":
    main()
