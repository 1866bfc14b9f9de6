"""The depth body stream's pure core: specs, camera -> human frame, the newest-frame mailbox, bad
frames counted, the missing-keypoint policy, recordings on disk, and the offline scorer's line."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from dataclasses import fields

import numpy as np
import pytest

from kagami.perception.bodydetect import BodyDetection, nothing
from kagami.perception.depthbody import DepthBodyStream, DepthMount, LatestFrame
from kagami.perception.depthrecord import Recording, RecordingWriter, to_millimetres
from kagami.perception.depthsources import DepthSpec, parse_depth_spec
from kagami.perception.pinhole import Intrinsics
from kagami.perception.sources import parse_source
from kagami.protocol import HUMAN_KEYPOINTS, DepthImage
from kagami.runtime.node import new_header

KAGAMI = [sys.executable, "-m", "kagami.cli"]
INTR = Intrinsics.from_hfov(320, 240, 70.0)


def image(depth_m: np.ndarray, seq: int = 0, source: str = "cam", age_s: float = 0.0,
          encoding: str = "16UC1") -> DepthImage:
    h = new_header(source, seq)
    if age_s:
        h = type(h)(source=h.source, seq=h.seq, stamp_ns=h.stamp_ns, wall_ns=h.wall_ns - int(age_s * 1e9))
    px = np.round(depth_m * 1000).astype("<u2") if encoding == "16UC1" else depth_m.astype("<f4")
    return DepthImage.from_array(h, px, fx=INTR.fx, fy=INTR.fy, cx=INTR.cx, cy=INTR.cy)


@pytest.mark.parametrize("text,spec", [("depth", DepthSpec("bus")), ("depth:sim:a.bvh", DepthSpec("sim", "a.bvh")),
                                       ("depth:sim:synthetic:wave", DepthSpec("sim", "synthetic:wave")),
                                       ("depth:rec:/tmp/x", DepthSpec("rec", "/tmp/x")),
                                       ("depth:realsense", DepthSpec("realsense"))])
def test_depth_specs_parse(text: str, spec: DepthSpec) -> None:
    body = parse_source(text, "body")
    assert body.kind == "depth" and parse_depth_spec(body.arg) == spec and str(spec) == text


@pytest.mark.parametrize("text,message", [("depth:sim", "needs an argument"), ("depth:kinect", "unknown depth"),
                                          ("depth:realsense:0", "takes no argument")])
def test_bad_depth_specs_are_clear(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_source(text, "body")


def test_default_mount_is_the_simulated_cameras_pose() -> None:
    from kagami.perception.depthscene import CameraSpec
    from kagami.perception.pinhole import CameraPose

    cam = CameraSpec()
    sim = CameraPose.looking_along_minus_x(np.array([cam.camera_distance_m, 0.0, cam.camera_height_m]),
                                           cam.camera_pitch_deg)
    pose = DepthMount().pose
    assert np.allclose(pose.matrix, sim.matrix)
    # the optical axes in the human frame: image right = the person's left (+y), down = -z, forward = -x
    assert np.allclose(pose.to_world(np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])) - pose.position,
                       [[0, 1, 0], [0, 0, -1], [-1, 0, 0]])
    with pytest.raises(ValueError):
        DepthMount(depth_camera_pitch_deg=95.0)


def test_latest_frame_keeps_the_newest_and_counts_the_dropped() -> None:
    box = LatestFrame()
    frames = [image(np.full((240, 320), 3.0), seq=k) for k in range(3)]
    for f in frames:
        box.put(f)
    assert box.take() is frames[-1] and box.take() is None
    assert (box.received, box.dropped) == (3, 2)


def test_simulated_frames_give_the_truth_in_the_human_frame() -> None:
    from kagami.perception.depthmsg import depth_image
    from kagami.perception.depthsim import render_synthetic

    stream = DepthBodyStream()
    for k, f in enumerate(render_synthetic(0.6, gesture="wave", noise="none", rate_hz=5)):
        out = stream.process(depth_image(f, new_header("cam", k)), time.time_ns())
        assert out is not None, stream.reason
        assert out.names == HUMAN_KEYPOINTS and np.all((out.confidence >= 0) & (out.confidence <= 1))
        assert np.allclose(out.camera, f.pose.to_camera(out.human))
        err = np.linalg.norm(out.human - f.keypoints_world, axis=1)
        assert np.median(err) < 0.06, err  # keypoints in the human frame, not the camera's
    assert stream.counts["depth_frames_detected"] == k + 1


def test_bad_frames_are_counted_and_give_nothing() -> None:
    stream = DepthBodyStream()
    zeros = np.zeros((240, 320))
    nan = np.full((240, 320), np.nan)
    wall = np.full((240, 320), 4.0)  # the room, nobody in it
    assert stream.process(image(zeros, 0), time.time_ns()) is None
    assert stream.process(image(nan, 1, encoding="32FC1"), time.time_ns()) is None
    assert stream.counts["depth_empty_frames"] == 2 and "no depth returns" in stream.reason
    assert stream.process(image(wall, 2), time.time_ns()) is None
    assert stream.counts["depth_no_person"] == 1 and "nobody" in stream.reason
    assert stream.process(image(wall, 1, age_s=0.1), time.time_ns()) is None  # lower seq, older stamp
    assert stream.counts["depth_out_of_order"] == 1 and "out-of-order" in stream.reason
    assert stream.process(image(wall, 3, age_s=5.0), time.time_ns()) is None
    assert stream.counts["depth_stale"] == 1 and "stale" in stream.reason


def _det(found: dict[str, tuple[float, float, float]]) -> BodyDetection:
    d = nothing("")
    for name, p in found.items():
        k = HUMAN_KEYPOINTS.index(name)
        d.points[k] = p
        d.confidence[k] = 0.9
    return d


def test_a_missing_keypoint_repeats_its_last_position_with_confidence_0_and_a_never_seen_one_is_left_out() -> None:
    seq = iter([_det({"head": (0, -0.5, 2.5), "left_wrist": (0.3, 0, 2.4)}),
                _det({"head": (0, -0.5, 2.5)}),
                nothing("nobody in view"),
                _det({"head": (0, -0.5, 2.5)})])
    stream = DepthBodyStream(detect=lambda *_: next(seq))
    frame = image(np.full((240, 320), 3.0))
    first = stream.process(frame, time.time_ns())
    assert first.names == ("head", "left_wrist") and np.allclose(first.confidence, 0.9)
    second = stream.process(image(np.full((240, 320), 3.0), 1), time.time_ns())
    assert second.names == ("head", "left_wrist") and second.confidence.tolist() == [0.9, 0.0]
    assert np.allclose(second.camera[1], (0.3, 0, 2.4))  # repeated, not made up
    assert stream.process(image(np.full((240, 320), 3.0), 2), time.time_ns()) is None  # the person left
    back = stream.process(image(np.full((240, 320), 3.0), 3), time.time_ns())
    assert back.names == ("head",)  # held positions were forgotten: nothing from before comes back
    assert stream.counts["depth_keypoints_missing"] == 7 + 8 + 8


def test_recording_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(0)
    mm = rng.integers(0, 6000, (240, 320)).astype(np.uint16)
    metres = mm.astype(np.float32) / 1000.0
    metres[0, 0] = np.nan
    w = RecordingWriter(tmp_path / "rec")
    assert w.add(mm, INTR, 10.0) and w.add(metres, INTR, 10.05)
    assert not w.add(mm[:100], INTR, 10.1) and w.skipped == 1  # another size: refused, counted
    w.close()
    rec = Recording.open(tmp_path / "rec")
    assert len(rec) == 2 and rec.intrinsics == INTR and np.allclose(rec.times, [0.0, 0.05])
    assert np.array_equal(rec.pixels(0), mm)
    assert np.array_equal(rec.pixels(1), to_millimetres(metres)) and rec.pixels(1)[0, 0] == 0
    with pytest.raises(ValueError, match="already holds"):
        RecordingWriter(tmp_path / "rec")
    with pytest.raises(FileNotFoundError, match="not a depth recording"):
        Recording.open(tmp_path)


def test_mount_options_are_service_options() -> None:
    from kagami.perception.service import PerceptionConfig

    names = {f.name for f in fields(DepthMount)}
    assert names and all(f.metadata.get("help") for f in fields(DepthMount))
    assert any(f.name == "depth" and f.metadata.get("flatten") for f in fields(PerceptionConfig)) and names


@pytest.mark.slow
def test_realsense_without_the_package_fails_cleanly() -> None:
    try:
        import pyrealsense2  # noqa: F401
        pytest.skip("pyrealsense2 is installed here: the missing-package path cannot be checked")
    except ImportError:
        pass
    for cmd in ([*KAGAMI, "depth", "realsense"],
                [sys.executable, "-m", "kagami.perception", "--body", "depth:realsense", "--head", "none",
                 "--connect", "tcp/127.0.0.1:1", "--listen", "tcp/127.0.0.1:0"]):
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        text = out.stdout + out.stderr
        assert out.returncode == 2 and "pyrealsense2" in text and "Traceback" not in text, text


@pytest.mark.slow
def test_score_prints_the_bench_line_and_writes_the_frames(tmp_path) -> None:
    out = subprocess.run([*KAGAMI, "depth", "score", "synthetic:wave", "--frames", "4", "--out",
                          str(tmp_path / "s.npz")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    num = r"(-?\d+(\.\d+)?|nan)"
    assert re.fullmatch(rf"BENCH depth-clip hand_err_mm_p50={num} hand_err_mm_p95={num} elbow_err_mm_p50={num} "
                        rf"shoulder_err_mm_p50={num} detected_pct={num} swaps=\d+ detect_ms_p50={num}", last), last
    data = np.load(tmp_path / "s.npz")
    assert data["points"].shape == data["truth"].shape == (4, 9, 3) and data["confidence"].shape == (4, 9)


def test_reach_gate_drops_a_hand_beyond_an_arms_reach() -> None:
    from kagami.perception.depthbody import reach_gate

    det = _det({"left_shoulder": (0.19, -0.3, 2.5), "left_elbow": (0.22, 0.0, 2.5), "left_wrist": (0.2, 1.0, 2.4),
                "right_shoulder": (-0.19, -0.3, 2.5), "right_wrist": (-0.5, -0.6, 2.3), "right_elbow": (-1, 0, 2.5)})
    gated, cut = reach_gate(det, 0.8, 0.5)
    names = [n for n, c in zip(HUMAN_KEYPOINTS, gated.confidence) if c > 0]
    assert cut == 2 and "left_wrist" not in names and "right_elbow" not in names  # 1.3 m and 0.85 m away
    assert {"left_elbow", "right_wrist", "left_shoulder"} <= set(names)
    assert np.all(np.isnan(gated.points[HUMAN_KEYPOINTS.index("left_wrist")]))
    assert reach_gate(det, 0.0, 0.0) == (det, 0)  # 0 disables
