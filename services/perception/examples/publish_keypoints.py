"""An external body keypoint source in a few lines: plain JSON over Zenoh, no Kagami imports.

Any program that can put JSON on a Zenoh key drives the robot the same way (C, C++, Rust, Java,
JavaScript, ... all have Zenoh bindings). Run it beside ``kagami up``::

    python publish_keypoints.py --connect tcp/127.0.0.1:7447 --robot talos

It sends a person whose right hand waves, at 14 Hz, for ``--seconds`` seconds.
"""

import argparse
import json
import math
import os
import time

import zenoh

NAMES = ["head", "neck", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
         "left_wrist", "right_wrist", "waist"]


def points(t: float) -> list[list[float]]:
    """Human frame: x forward, y to the person's left, z up, metres, origin between the feet."""
    swing = 0.12 * math.sin(2 * math.pi * 1.5 * t)
    return [[0.02, 0.0, 1.62], [0.0, 0.0, 1.45], [0.0, 0.19, 1.42], [0.0, -0.19, 1.42],
            [0.0, 0.22, 1.13], [0.05, -0.48, 1.40], [0.07, 0.26, 0.88], [0.10, -0.48 + swing, 1.65],
            [0.0, 0.0, 1.00]]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447")
    ap.add_argument("--robot", default="talos")
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:
        pub = session.declare_publisher(f"kagami/{args.robot}/human/keypoints",
                                        encoding=zenoh.Encoding("application/json;kagami.BodyKeypoints/1"))
        source, start = f"example-{os.getpid()}", time.monotonic()
        for seq in range(int(args.seconds * 14)):
            t = time.monotonic() - start
            msg = {"header": {"source": source, "seq": seq, "stamp_ns": time.monotonic_ns(), "wall_ns": time.time_ns()},
                   "names": NAMES, "points": points(t), "confidence": [1.0] * len(NAMES), "frame": "human"}
            pub.put(json.dumps(msg))
            time.sleep(max(0.0, start + (seq + 1) / 14 - time.monotonic()))


if __name__ == "__main__":
    main()
