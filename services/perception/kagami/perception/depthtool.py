"""``kagami depth sim SOURCE``: the simulated time-of-flight camera on the bus (paper Section III).

A sensor process, not the detector: it renders the person of SOURCE (a BVH clip, or ``synthetic``
/ ``synthetic:GESTURE`` for the procedural demonstrator) with :class:`DepthSimulator` at
``--rate-hz`` and publishes every frame as a ``DepthImage`` on ``sensor/depth`` and its ground
truth on ``sensor/depth/truth`` (the nine descriptors in the camera frame, same header). A clip
loops until Ctrl-C or ``--seconds``. Health and liveliness as ``depth-sim`` (``kagami status``).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Sequence

from kagami.protocol import BodyKeypoints, DepthImage
from kagami.runtime import EXIT_OK, EXIT_USAGE, install_signal_handlers, tool_node, tool_parser

SYNTHETIC = "synthetic"


COMMANDS = {"sim": "publish a simulated time-of-flight camera's frames and their ground truth"}


def _sim_parser():  # noqa: ANN202 - argparse.ArgumentParser
    sim = tool_parser("depth sim", "Publish the frames of a simulated time-of-flight camera on sensor/depth "
                                   "and their ground truth on sensor/depth/truth (Section III).")
    sim.add_argument("source", help="a BVH clip, or 'synthetic' / 'synthetic:GESTURE' (the procedural demonstrator)")
    sim.add_argument("--rate-hz", type=float, default=30.0, help="frames per second [30]")
    sim.add_argument("--fps", type=float, default=None, help="the clip's frame rate, overriding its header "
                                                             "(the CMU clips want 60)")
    sim.add_argument("--noise", default="default", help="ToF noise preset: default | none [default]")
    sim.add_argument("--seed", type=int, default=0, help="noise seed [0]")
    sim.add_argument("--encoding", choices=("16UC1", "32FC1"), default="16UC1",
                     help="pixels: uint16 millimetres or float32 metres [16UC1]")
    sim.add_argument("--seconds", type=float, default=0.0, help="stop after this long (0: until Ctrl-C)")
    return sim


def _skeleton(source: str, fps: float | None):  # noqa: ANN202 - a humanbody Skeleton
    """The person of ``source``: the demonstrator, or a BVH clip (at ``fps`` when given)."""
    from . import bvh
    from .humanbody import clip_skeleton, synthetic_skeleton

    if source == SYNTHETIC or source.startswith(SYNTHETIC + ":"):
        return synthetic_skeleton(source.partition(":")[2])
    return clip_skeleton(bvh.load_bvh(source, fps=fps))


def sim_main(argv: Sequence[str]) -> int:
    args = _sim_parser().parse_args(list(argv))
    os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is first imported: headless rendering
    from . import bvh
    from .depthmsg import depth_image, truth_keypoints
    from .depthsim import DepthSimulator
    from .tofnoise import noise_preset

    if not args.rate_hz > 0 or args.seconds < 0:
        print("kagami depth sim: --rate-hz must be positive and --seconds not negative", file=sys.stderr)
        return EXIT_USAGE
    try:
        noise = noise_preset(args.noise)
        skeleton = _skeleton(args.source, args.fps)
    except (ValueError, OSError, bvh.BVHError) as exc:
        print(f"kagami depth sim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    camera: list[DepthSimulator] = []  # made on the loop's thread: an EGL context is current on one thread only
    duration = getattr(skeleton, "duration", None)
    node = tool_node(args, "depth-sim", announce=True, principal="camera")
    install_signal_handlers(node.stop)
    images = node.publisher("sensor/depth", DepthImage)
    truths = node.publisher("sensor/depth/truth", BodyKeypoints)
    t0 = time.monotonic()

    def tick(_now_ns: int) -> None:
        t = time.monotonic() - t0
        if not camera:
            camera.append(DepthSimulator(noise=noise, seed=args.seed))
        frame = camera[0].frame(skeleton.at(t % duration if duration else t), t)
        header = images.header()
        images.put(depth_image(frame, header, args.encoding))
        truths.put(truth_keypoints(frame, header))

    node.rate_loop(args.rate_hz, tick, name="depth-sim")
    if args.seconds:
        threading.Timer(args.seconds, node.stop.set).start()
    try:
        node.run()
    finally:
        node.close()
    return EXIT_OK


def main(argv: Sequence[str]) -> int:
    argv = list(argv)
    if not argv or argv[0] not in COMMANDS:
        print("usage: kagami depth COMMAND ...\n" + "\n".join(f"  {c:<6}{h}" for c, h in COMMANDS.items()),
              file=sys.stderr if argv else sys.stdout)
        return EXIT_USAGE if argv and argv[0] not in ("-h", "--help") else EXIT_OK
    return sim_main(argv[1:])
