"""The synchronizer on real human motion: a recorded right-hand wave (Bandai Namco motion
dataset, 30 fps) sampled like a ~14 Hz keypoint stream with jittered spacing; the frames at the
held-out mocap frames are compared with the recording."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.protocol import BodyKeypoints, Header
from kagami.sync.core import Synchronizer, SyncSettings
from support.harness import shared_data

MS = 1_000_000
T0 = 10 ** 12


def test_interpolated_frames_match_recorded_motion() -> None:
    bvh = pytest.importorskip("kagami.perception.bvh", reason="needs the perception package's BVH reader")
    path = shared_data("mocap", "bandai_namco", "dataset-2_wave-right-hand_normal_001.bvh")
    clip = bvh.load_bvh(path)
    pts = bvh.human_points(clip)
    names = ["right_wrist", "right_elbow", "left_wrist"]
    track = np.stack([pts[n] for n in names], axis=1)  # (F, 3, 3)
    dt = clip.frame_time
    rng = np.random.default_rng(11)
    used, k = [], 0
    while k < clip.n_frames:
        used.append(k)
        k += int(rng.choice([2, 2, 3]))  # 15 Hz or 10 Hz spacing: a jittered ~14 Hz stream
    sync = Synchronizer(SyncSettings(delay_s=0, buffer_size=len(used), body_timeout_s=1000.0))
    for seq, f in enumerate(used):
        t = T0 + int(round(f * dt * 1e9))
        msg = BodyKeypoints(header=Header(source="mocap", seq=seq, stamp_ns=t, wall_ns=t),
                            names=names, points=track[f].tolist(), confidence=[1.0] * 3)
        assert sync.on_keypoints(msg, t, t) in ("first", "new")
    held_out = [f for f in range(used[1], used[-2]) if f not in set(used)]
    err_h, err_lin = [], []
    for f in held_out:
        t = T0 + int(round(f * dt * 1e9))
        frame = sync.build(t)
        got = np.array(frame.body.values)
        err_h.append(np.linalg.norm(got - track[f], axis=1).max())
        lo = max(u for u in used if u < f)
        hi = min(u for u in used if u > f)
        s = (f - lo) / (hi - lo)
        err_lin.append(np.linalg.norm((1 - s) * track[lo] + s * track[hi] - track[f], axis=1).max())
    err_h, err_lin = np.array(err_h), np.array(err_lin)
    print(f"held-out frames {len(held_out)}: hermite median {np.median(err_h) * 1e3:.2f} mm, "
          f"p95 {np.percentile(err_h, 95) * 1e3:.2f} mm; linear median {np.median(err_lin) * 1e3:.2f} mm")
    assert len(held_out) > 50
    assert np.median(err_h) < 0.01  # a hand waving at up to ~3 m/s, rebuilt within 1 cm (median)
    assert np.median(err_h) <= np.median(err_lin)  # the C1 interpolant beats the straight line
