"""``kagami headpose FILE``: the offline form of the head stream (paper Section VI).

Runs the face tracker on every frame of a video file (or on one still image: png, jpg, ...) and
prints one CSV row per frame::

    time,pan,tilt,tracked
    0.000000,0.000000,0.000000,1

(time in seconds from the video's frame rate, pan/tilt in radians, or degrees with ``--degrees``,
tracked 1/0), then a last line ``BENCH headpose frames=N tracked=K fps=F`` where F is frames
processed per second (decode plus tracking, one core). Each acquisition of a face (which person is
followed) is reported on stderr with its box. A still image gives one row at time 0 whose angles
are 0: they are measured from the reference, the first face seen (Section VI's increments).
Exit codes: 0 done, 2 bad arguments or an unreadable file.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

EXIT_OK = 0
EXIT_USAGE = 2


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="kagami headpose", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("video", metavar="FILE",
                   help="video file (anything OpenCV decodes) or a still image (png, jpg, ...)")
    p.add_argument("--focal-px", type=float, default=None, help="focal length in pixels [default: frame width]")
    p.add_argument("--pan-sign", type=float, default=1.0, choices=(1.0, -1.0),
                   help="+1: face moving to the image right is pan > 0; -1 for a mirrored camera [default: 1]")
    p.add_argument("--tilt-sign", type=float, default=1.0, choices=(1.0, -1.0),
                   help="+1: face moving up is tilt > 0 [default: 1]")
    p.add_argument("--smoothing", type=float, default=0.6, help="box smoothing weight of a new detection [default: 0.6]")
    p.add_argument("--hold-frames", type=int, default=2, help="frames without a face still reported tracked [default: 2]")
    p.add_argument("--lose-frames", type=int, default=20, help="frames without a face before the person is "
                                                               "forgotten [default: 20]")
    p.add_argument("--degrees", action="store_true", help="print angles in degrees instead of radians")
    return p


def headpose_main(argv: list[str] | None = None) -> int:
    """Entry point of ``kagami headpose``; returns the exit code."""
    args = _parser().parse_args(argv)
    import cv2

    from .face import TrackerConfig
    from .headpose import AngleConfig, HeadPoseEstimator
    from .video import open_frames

    cv2.setNumThreads(1)
    try:
        angles = AngleConfig(args.focal_px, args.pan_sign, args.tilt_sign)
        tracker = TrackerConfig(smoothing=args.smoothing, hold_frames=args.hold_frames, lose_frames=args.lose_frames)
        video = open_frames(args.video)
    except (OSError, ValueError) as exc:
        print(f"kagami headpose: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    estimator = HeadPoseEstimator(angles, tracker)
    scale = 180.0 / math.pi if args.degrees else 1.0
    out = sys.stdout
    out.write("time,pan,tilt,tracked\n")
    frames = tracked = acquisitions = 0
    start = time.perf_counter()
    try:
        for t, frame in video.frames():
            s = estimator.update(frame)
            frames += 1
            tracked += int(s.tracked)
            if estimator.tracker.acquisitions > acquisitions and s.box is not None:
                acquisitions = estimator.tracker.acquisitions
                b = s.box
                print(f"kagami headpose: face acquired at t={t:.3f} s: box x={b.x:.0f} y={b.y:.0f} w={b.w:.0f} "
                      f"h={b.h:.0f} px (the largest face in view)", file=sys.stderr)
            out.write(f"{t:.6f},{s.pan * scale:.6f},{s.tilt * scale:.6f},{int(s.tracked)}\n")
    finally:
        video.close()
    elapsed = time.perf_counter() - start
    fps = frames / elapsed if elapsed > 0 else 0.0
    if frames == 0:
        print(f"kagami headpose: error: {args.video} has no decodable frames", file=sys.stderr)
        return EXIT_USAGE
    out.write(f"BENCH headpose frames={frames} tracked={tracked} fps={fps:.1f}\n")
    out.flush()
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(headpose_main())
