"""Frame-building cost of the synchronizer (paper Section II-A).

Fills the buffers with 14 Hz keypoints (9 descriptors, the BodyKeypoints set) and 20 Hz head
poses from a smooth trajectory, holds two nudges, then times one 200 Hz tick's work per frame:
interpolate both streams + build the TaskFrame + encode it (what the service does per tick),
sweeping the target time over the buffered span. Last line:
``BENCH sync frame_us_p50=... frame_us_p99=... build_us_p50=... encode_us_p50=... n=...``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from kagami.protocol import BodyKeypoints, Header, HeadPose, NudgeSpec, SpeechCommand, encode
from kagami.sync.core import Synchronizer, SyncSettings

NAMES = ["head", "neck", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist",
         "right_wrist", "waist"]
MS = 1_000_000


def filled(t0: int, w0: int, seconds: float) -> Synchronizer:
    sync = Synchronizer(SyncSettings())
    for k in range(int(seconds * 14)):
        t = t0 + int(k * 1e9 / 14)
        s = (t - t0) / 1e9
        pts = [[0.1 * i + 0.05 * math.sin(2 + s + i), 0.02 * i, 1.0 + 0.03 * math.cos(s * 3 + i)] for i in range(len(NAMES))]
        sync.on_keypoints(BodyKeypoints(header=Header(source="p", seq=k, stamp_ns=t, wall_ns=w0 + t - t0), names=NAMES,
                                        points=pts, confidence=[1.0] * len(NAMES)), t + MS, w0 + t - t0 + MS)
    for k in range(int(seconds * 20)):
        t = t0 + int(k * 1e9 / 20)
        sync.on_head(HeadPose(header=Header(source="f", seq=k, stamp_ns=t, wall_ns=w0 + t - t0), pan=0.1 * math.sin(k),
                              tilt=0.0), t + MS, w0 + t - t0 + MS)
    for seq, d in enumerate(("right_wrist", "left_wrist")):
        sync.on_speech(SpeechCommand(header=Header(source="s", seq=seq, stamp_ns=t0, wall_ns=w0), text="n",
                                     command=NudgeSpec(descriptor=d, displacement=[0.0, 0.0, 0.02])), t0)
    return sync


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=20000, help="frames to time")
    args = ap.parse_args()
    t0, w0 = 10 ** 12, time.time_ns()
    span = 2.0  # the buffer holds 32 samples: about 2.3 s of keypoints
    sync = filled(t0, w0, span)
    total, build, enc = [], [], []
    first = t0 + int(0.3e9)
    for i in range(args.frames):
        now = first + int((i * 5 * MS) % int((span - 0.2) * 1e9))
        a = time.perf_counter_ns()
        built = sync.build(now)
        b = time.perf_counter_ns()
        payload = encode(built.message(Header(source="sync", seq=i, stamp_ns=now, wall_ns=w0, origin=built.origin)))
        c = time.perf_counter_ns()
        total.append((c - a) / 1e3)
        build.append((b - a) / 1e3)
        enc.append((c - b) / 1e3)
    total_a, build_a, enc_a = map(np.asarray, (total, build, enc))
    for name, s in (("frame (build+message+encode)", total_a), ("interpolate+nudges", build_a),
                    ("message+encode", enc_a)):
        p = np.percentile(s, [50, 90, 99])
        print(f"{name:30s} p50={p[0]:7.1f} us  p90={p[1]:7.1f} us  p99={p[2]:7.1f} us  max={s.max():8.1f} us")
    print(f"payload {len(payload)} bytes, {len(NAMES)} descriptors; 200 Hz budget is 5000 us per frame")
    print(f"BENCH sync frame_us_p50={np.percentile(total_a, 50):.1f} frame_us_p99={np.percentile(total_a, 99):.1f} "
          f"build_us_p50={np.percentile(build_a, 50):.1f} encode_us_p50={np.percentile(enc_a, 50):.1f} n={len(total_a)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
