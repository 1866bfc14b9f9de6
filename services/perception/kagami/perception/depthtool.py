"""``kagami depth sim|play|realsense|record|score``: depth cameras on the bus, recordings, offline scoring.

* ``sim SOURCE`` — the simulated time-of-flight camera (paper Section III's sensor, a BVH clip or
  ``synthetic[:GESTURE]``): every frame as a ``DepthImage`` on ``sensor/depth`` and its ground
  truth on ``sensor/depth/truth`` (same header); a clip loops. Health and liveliness ``depth-sim``.
* ``play DIR`` — a recording (:mod:`.depthrecord`) at its own timing (``--loop``), from when the
  first subscriber of ``sensor/depth`` appears. ``depth-play``.
* ``realsense`` — a live Intel RealSense (optional ``pyrealsense2``). ``depth-realsense``.
* ``record DIR`` — writes the frames arriving on ``sensor/depth`` (from any of the above, the
  perception service's built-in camera or a user's own program) as a recording.
* ``score CLIP`` — renders a clip through the simulated camera, detects every frame with the
  tracker and scores it against the truth; last line ``BENCH depth-clip …``.

A source that cannot start (a missing file or package, no camera) exits with code 2 and one line.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Sequence

from kagami.protocol import BodyKeypoints, DepthImage
from kagami.runtime import EXIT_ERROR, EXIT_OK, EXIT_USAGE, install_signal_handlers, tool_node, tool_parser

from .depthsources import FrameSource, SourceUnavailable

COMMANDS = {"sim": "publish a simulated time-of-flight camera's frames and their ground truth",
            "play": "publish a depth recording at its own timing",
            "realsense": "publish a live Intel RealSense camera (needs pyrealsense2)",
            "record": "write the frames on sensor/depth to a recording folder",
            "score": "score the body detector on a clip through the simulated camera (BENCH depth-clip)"}


def _fail(command: str, message: str, code: int = EXIT_USAGE) -> int:
    print(f"kagami depth {command}: {message}", file=sys.stderr)
    return code


def _seconds_arg(parser) -> None:  # noqa: ANN001 - argparse.ArgumentParser
    parser.add_argument("--seconds", type=float, default=0.0, help="stop after this long (0: until Ctrl-C)")


def serve(args, command: str, source: FrameSource, *, wait_for_subscriber: bool = False) -> int:  # noqa: ANN001
    """Publish ``source``'s frames (and truth) until Ctrl-C, ``--seconds`` or the source's end;
    ``wait_for_subscriber``: start the source once someone subscribes (a recording's start is not lost)."""
    from .depthmsg import camera_messages

    node = tool_node(args, f"depth-{command}", announce=True, principal="camera")
    install_signal_handlers(node.stop)
    images = node.publisher("sensor/depth", DepthImage)
    truths = node.publisher("sensor/depth/truth", BodyKeypoints)
    failed: list[str] = []

    def emit(frame) -> None:  # noqa: ANN001 - a CameraFrame
        image, truth = camera_messages(frame, images.header())
        images.put(image)
        if truth is not None:
            truths.put(truth)

    def run() -> None:
        while wait_for_subscriber and not images.matched() and not node.stop.wait(0.05):
            pass
        try:
            source.run(node.stop, emit)
        except Exception as exc:  # noqa: BLE001 - reported, the tool exits 1
            failed.append(str(exc))
        node.stop.set()

    thread = threading.Thread(target=run, name=f"depth-{command}", daemon=True)
    thread.start()
    if args.seconds:
        threading.Timer(args.seconds, node.stop.set).start()
    try:
        node.run()
    finally:
        node.stop.set()
        thread.join(timeout=5.0)
        node.close()
    return _fail(command, f"the source failed: {failed[0]}", EXIT_ERROR) if failed else EXIT_OK


def sim_main(argv: Sequence[str]) -> int:
    p = tool_parser("depth sim", "Publish the frames of a simulated time-of-flight camera on sensor/depth "
                                 "and their ground truth on sensor/depth/truth (Section III).")
    p.add_argument("source", help="a BVH clip, or 'synthetic' / 'synthetic:GESTURE' (the procedural demonstrator)")
    p.add_argument("--rate-hz", type=float, default=30.0, help="frames per second [30]")
    p.add_argument("--fps", type=float, default=None, help="the clip's frame rate, overriding its header "
                                                           "(the CMU clips want 60)")
    p.add_argument("--noise", default="default", help="ToF noise preset: default | none [default]")
    p.add_argument("--seed", type=int, default=0, help="noise seed [0]")
    p.add_argument("--encoding", choices=("16UC1", "32FC1"), default="16UC1",
                   help="pixels: uint16 millimetres or float32 metres [16UC1]")
    _seconds_arg(p)
    args = p.parse_args(list(argv))
    os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is first imported: headless rendering
    from .depthsources import sim_camera

    if not args.rate_hz > 0 or args.seconds < 0:
        return _fail("sim", "--rate-hz must be positive and --seconds not negative")
    try:
        source = sim_camera(args.source, rate_hz=args.rate_hz, fps=args.fps, noise=args.noise, seed=args.seed,
                            encoding=args.encoding)
    except ValueError as exc:
        return _fail("sim", str(exc))
    return serve(args, "sim", source)


def play_main(argv: Sequence[str]) -> int:
    p = tool_parser("depth play", "Publish a depth recording (kagami depth record) on sensor/depth at its "
                                  "own timing.")
    p.add_argument("folder", help="a recording folder (camera.json, frames.csv, 16-bit PNGs)")
    p.add_argument("--loop", choices=("true", "false"), default="true", help="loop the recording [true]")
    _seconds_arg(p)
    args = p.parse_args(list(argv))
    from .depthsources import rec_camera

    try:
        source = rec_camera(args.folder, loop=args.loop == "true")
    except SourceUnavailable as exc:
        return _fail("play", str(exc))
    return serve(args, "play", source, wait_for_subscriber=True)


def realsense_main(argv: Sequence[str]) -> int:
    p = tool_parser("depth realsense", "Publish a live Intel RealSense depth stream on sensor/depth "
                                       "(optional extra: pip install 'kagami-perception[realsense]').")
    _seconds_arg(p)
    args = p.parse_args(list(argv))
    from .depthsources import realsense_camera

    try:
        source = realsense_camera()
    except SourceUnavailable as exc:
        return _fail("realsense", str(exc))
    return serve(args, "realsense", source)


def record_main(argv: Sequence[str]) -> int:
    p = tool_parser("depth record", "Write the depth frames on sensor/depth to a recording folder "
                                    "(camera.json, frames.csv, one 16-bit PNG per frame, millimetres).")
    p.add_argument("folder", help="a new folder (refused if it already holds a recording)")
    _seconds_arg(p)
    args = p.parse_args(list(argv))
    import numpy as np

    from .depthbody import image_depth
    from .depthrecord import RecordingWriter

    if args.seconds < 0:
        return _fail("record", "--seconds must not be negative")
    try:
        writer = RecordingWriter(args.folder)
    except (OSError, ValueError) as exc:
        return _fail("record", str(exc))
    lock = threading.Lock()
    node = tool_node(args, "depth-record", principal="recorder")
    install_signal_handlers(node.stop)

    def on_frame(msg: DepthImage) -> None:
        depth, intr = image_depth(msg)
        pixels = np.asarray(msg.to_array()) if msg.encoding == "16UC1" else depth  # exact millimetres as sent
        with lock:
            if not node.stop.is_set():
                writer.add(pixels, intr, msg.header.stamp_ns / 1e9)

    node.subscribe("sensor/depth", DepthImage, on_frame)
    deadline = time.monotonic() + args.seconds if args.seconds else None
    try:
        while not node.stop.wait(0.1):
            if deadline is not None and time.monotonic() >= deadline:
                break
    finally:
        node.stop.set()
        with lock:
            writer.close()
        node.close()
    note = f", {writer.skipped} skipped (another image size or intrinsics)" if writer.skipped else ""
    print(f"kagami depth record: {writer.count} frames written to {args.folder}{note}", file=sys.stderr)
    return EXIT_OK if writer.count else EXIT_ERROR


def score_main(argv: Sequence[str]) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="kagami depth score", description="Render a clip through the simulated "
                                "time-of-flight camera, detect every frame (detector + tracker) and score it "
                                "against the ground truth. Last line: BENCH depth-clip ...")
    p.add_argument("clip", help="a BVH clip, or 'synthetic' / 'synthetic:GESTURE'")
    p.add_argument("--noise", choices=("default", "none"), default="default", help="ToF noise [default]")
    p.add_argument("--out", default="", help="write per-frame detections and truth to this .npz")
    p.add_argument("--frames", type=int, default=0, help="at most this many frames (0: the whole clip)")
    p.add_argument("--fps", type=float, default=None, help="the clip's frame rate (the CMU clips want 60)")
    p.add_argument("--rate-hz", type=float, default=30.0, help="camera frames per second of clip time [30]")
    p.add_argument("--seed", type=int, default=0, help="noise seed [0]")
    args = p.parse_args(list(argv))
    os.environ.setdefault("MUJOCO_GL", "egl")
    import cv2

    from . import bvh
    from .depthscore import clip_line, score_frames
    from .depthsim import render_clip, render_skeleton, frame_times
    from .humanbody import synthetic_skeleton

    if args.frames < 0 or not args.rate_hz > 0:
        return _fail("score", "--frames must not be negative and --rate-hz must be positive")
    n = args.frames or None
    try:
        if args.clip == "synthetic" or args.clip.startswith("synthetic:"):
            skeleton = synthetic_skeleton(args.clip.partition(":")[2])
            seconds = (n or 300) / args.rate_hz
            frames = render_skeleton(skeleton, frame_times(seconds, args.rate_hz, n), noise=args.noise, seed=args.seed)
        else:
            frames = render_clip(args.clip, fps=args.fps, noise=args.noise, seed=args.seed, rate_hz=args.rate_hz, n=n)
    except (OSError, ValueError, bvh.BVHError) as exc:
        return _fail("score", str(exc))
    cv2.setNumThreads(1)  # detection timed on one core
    run = score_frames(frames, keep=bool(args.out))
    if args.out:
        import numpy as np

        np.savez_compressed(args.out, **run.arrays())
    s = run.score
    print(s.line())
    print(clip_line(s))
    return EXIT_OK


HANDLERS = {"sim": sim_main, "play": play_main, "realsense": realsense_main, "record": record_main,
            "score": score_main}


def main(argv: Sequence[str]) -> int:
    argv = list(argv)
    if not argv or argv[0] not in COMMANDS:
        print("usage: kagami depth COMMAND ...\n" + "\n".join(f"  {c:<10}{h}" for c, h in COMMANDS.items()),
              file=sys.stderr if argv else sys.stdout)
        return EXIT_USAGE if argv and argv[0] not in ("-h", "--help") else EXIT_OK
    return HANDLERS[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
