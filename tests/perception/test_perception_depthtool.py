"""``kagami depth sim`` as a real process on a real Zenoh bus: depth frames and their ground truth.

The simulated time-of-flight camera publishes a ``DepthImage`` (binary encoding) on ``sensor/depth``
and the nine descriptors in the camera frame on ``sensor/depth/truth`` under the same header; the
frames agree with their truth (the depth at the head keypoint's pixel is the head's surface, a few
centimetres in front of the keypoint), and bad arguments end with a clear message, not a traceback.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from kagami.protocol import HUMAN_KEYPOINTS, BodyKeypoints, DepthImage

pytestmark = [pytest.mark.slow]

KAGAMI = [sys.executable, "-m", "kagami.cli"]
HEAD_RADIUS_M = 0.15
"""Generous: the head keypoint sits inside the head volume, behind the surface the camera sees."""


def test_depth_sim_publishes_frames_with_their_truth(bus) -> None:
    images = bus.collect("sensor/depth", DepthImage)
    truths = bus.collect("sensor/depth/truth", BodyKeypoints)
    proc = subprocess.Popen([*KAGAMI, "depth", "sim", "synthetic", "--noise", "none", "--rate-hz", "10",
                             *bus.client_args()], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        frames = images.wait_count(3, timeout=90)
        truth_by_seq = {t.header.seq: t for t in truths.wait_count(3, timeout=30)}
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    paired = [(f, truth_by_seq[f.header.seq]) for f in frames if f.header.seq in truth_by_seq]
    assert paired, "no depth frame had its ground truth under the same header"
    for image, truth in paired:
        assert (image.width, image.height, image.encoding) == (320, 240, "16UC1")
        assert truth.frame == image.frame == "depth_camera" and truth.names == list(HUMAN_KEYPOINTS)
        assert truth.header.stamp_ns == image.header.stamp_ns
        depth_m = np.asarray(image.to_array()).astype(float) / 1000.0
        assert 0.3 < np.count_nonzero(depth_m) / depth_m.size <= 1.0  # the room returns; edges may not
        head = np.asarray(truth.points[truth.names.index("head")])
        u = round(image.fx * head[0] / head[2] + image.cx)
        v = round(image.fy * head[1] / head[2] + image.cy)
        assert 0 <= u < image.width and 0 <= v < image.height, "the person's head is out of view"
        assert head[2] - HEAD_RADIUS_M < depth_m[v, u] < head[2], (depth_m[v, u], head)


@pytest.mark.parametrize("args,message", [(["nope.bvh"], "does not exist"),
                                          (["synthetic", "--noise", "loud"], "unknown noise preset"),
                                          (["synthetic", "--rate-hz", "0"], "must be positive")])
def test_depth_sim_bad_arguments_are_clear(args: list[str], message: str) -> None:
    out = subprocess.run([*KAGAMI, "depth", "sim", *args], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and message in out.stderr and "Traceback" not in out.stderr, out.stderr
