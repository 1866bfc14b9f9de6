"""Contract tests: the depth body detector in the real perception service, recordings and playback,
on a real Zenoh bus (loopback). Frames come from the real simulated ToF camera (MuJoCo)."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from kagami.perception.depthmsg import depth_image
from kagami.perception.depthrecord import Recording
from kagami.protocol import (HUMAN_KEYPOINTS, BodyKeypoints, DepthImage, ServiceHealth, SourceControl, encode,
                             encoding_string)
from kagami.runtime.node import new_header

pytestmark = [pytest.mark.slow]
KAGAMI = [sys.executable, "-m", "kagami.cli"]


@pytest.fixture(scope="module")
def frames():
    from kagami.perception.depthsim import render_synthetic

    return list(render_synthetic(0.8, gesture="wave", rate_hz=5))


def health(bus, pred, timeout=15.0) -> ServiceHealth:
    return bus.collect("health/perception", ServiceHealth).wait_for(pred, timeout)


def fresh(frame, seq: int) -> DepthImage:
    return depth_image(frame, new_header("test-camera", seq))


def test_detector_service_on_bus_frames_and_bad_payloads(bus, start_service, frames) -> None:
    human = bus.collect("human/keypoints", BodyKeypoints)
    camera = bus.collect("perception/depth/keypoints", BodyKeypoints)
    start_service("perception", "--body", "depth", "--head", "none")
    pub = bus.publisher("sensor/depth", DepthImage)
    assert pub.wait_matched(10)
    sent = {}
    for seq, f in enumerate(frames):
        msg = fresh(f, seq)
        sent[seq] = f
        pub.put(msg)
        time.sleep(0.25)  # slower than the detector's 14 Hz loop: every frame is detected
    got = human.wait_count(len(frames) - 1, timeout=20)
    cams = camera.wait_count(len(got), timeout=10)
    for m in got:
        assert m.frame == "human" and m.names == list(HUMAN_KEYPOINTS)
        assert all(0.0 <= c <= 1.0 for c in m.confidence) and np.mean(m.confidence) > 0.3
        truth = sent[m.header.origin.seq]
        assert m.header.origin.source == "test-camera"  # traced to the depth frame
        err = np.linalg.norm(np.array(m.points) - truth.keypoints_world, axis=1)
        assert np.median(err) < 0.08, err  # the human frame, as the BVH source gives it
    for c in cams:
        assert c.frame == "depth_camera" and c.header.origin.source == "test-camera"
        truth = sent[c.header.origin.seq]
        assert np.median(np.linalg.norm(np.array(c.points) - truth.keypoints_cam, axis=1)) < 0.08

    # bad input: truncated payload, all-zero frame, NaN frame, stale frame -> counted, nothing published
    before = len(human.messages)
    good = fresh(frames[0], 100)
    bus.put_raw("sensor/depth", encode(good)[:-1000], encoding_string(DepthImage))
    k = frames[0].intrinsics
    blank = DepthImage.from_array(new_header("test-camera", 101), np.zeros((240, 320), "<u2"), fx=k.fx, fy=k.fy,
                                  cx=k.cx, cy=k.cy)
    nan = DepthImage.from_array(new_header("test-camera", 102), np.full((240, 320), np.nan, "<f4"), fx=k.fx,
                                fy=k.fy, cx=k.cx, cy=k.cy)
    h = new_header("test-camera", 103)
    stale = depth_image(frames[1], type(h)(source=h.source, seq=h.seq, stamp_ns=h.stamp_ns,
                                           wall_ns=h.wall_ns - 5 * 10**9))
    for m in (blank, nan, stale):
        pub.put(m)
        time.sleep(0.25)
    hl = health(bus, lambda x: x.counters.get("depth_stale", 0) >= 1)
    time.sleep(0.5)
    assert len(human.messages) == before, "keypoints were published for a bad frame"
    c = hl.counters
    assert c.get("decode_errors:sensor/depth", 0) >= 1 and c["depth_empty_frames"] >= 2, c
    assert hl.state == "degraded" and "stale" in hl.message, hl.message
    pub.put(fresh(frames[2], 104))  # a person again: the stream resumes
    human.wait_for(lambda m: m.header.origin.seq == 104, timeout=10)
    hl = health(bus, lambda x: x.counters.get("depth_frames_detected", 0) > len(got))
    assert hl.state == "ok" and "person detected" in hl.message


def test_perception_runs_the_simulated_camera_itself(bus, start_service) -> None:
    human = bus.collect("human/keypoints", BodyKeypoints)
    images = bus.collect("sensor/depth", DepthImage)
    truths = bus.collect("sensor/depth/truth", BodyKeypoints)
    start_service("perception", "--body", "depth:sim:synthetic:wave", "--head", "none", "--depth-sim-rate-hz",
                  "5", "--body-rate-hz", "10", timeout=60)
    got = human.wait_count(3, timeout=60)
    assert images.wait_count(3, timeout=10) and truths.wait_count(3, timeout=10)
    by_seq = {t.header.seq: t for t in truths.messages}
    assert any(m.header.origin.seq in by_seq for m in got)
    assert all(m.names == list(HUMAN_KEYPOINTS) for m in got[1:])
    hl = health(bus, lambda x: x.counters.get("depth_frames_detected", 0) >= 3)
    assert "body depth:sim:synthetic:wave: person detected" in hl.message

    # console requests: a start re-poses the simulated person; a stop is rejected (a camera runs on)
    control = bus.publisher("perception/control", SourceControl)
    assert control.wait_matched(10)
    control.put(SourceControl(header=control.header(), action="start", source="synthetic", item="raise_both"))
    health(bus, lambda x: "body depth:sim:synthetic:raise_both:" in x.message)
    control.put(SourceControl(header=control.header(), action="stop"))
    hl = health(bus, lambda x: x.counters.get("control_rejected", 0) >= 1)
    assert "only a start request re-poses" in hl.message


def test_record_then_play_round_trip(bus, tmp_path) -> None:
    rng = np.random.default_rng(1)
    pixels = [rng.integers(0, 5000, (48, 64)).astype("<u2") for _ in range(5)]
    folder = tmp_path / "rec"
    rec = subprocess.Popen([*KAGAMI, "depth", "record", str(folder), "--seconds", "30", *bus.client_args()],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        pub = bus.publisher("sensor/depth", DepthImage)
        assert pub.wait_matched(30)
        for seq, px in enumerate(pixels):
            pub.put(DepthImage.from_array(new_header("test-camera", seq), px, fx=60.0, fy=60.0, cx=31.5, cy=23.5))
            time.sleep(0.1)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not (folder / "frames.csv").is_file():
            time.sleep(0.1)
        time.sleep(1.0)
    finally:
        rec.terminate()
        out, _ = rec.communicate(timeout=30)
    assert rec.returncode == 0 and "5 frames written" in out, out
    recording = Recording.open(folder)
    assert len(recording) == 5 and recording.intrinsics.fx == 60.0
    assert np.allclose(np.diff(recording.times), 0.1, atol=0.08)
    assert all(np.array_equal(recording.pixels(k), px) for k, px in enumerate(pixels))

    images = bus.collect("sensor/depth", DepthImage)
    play = subprocess.run([*KAGAMI, "depth", "play", str(folder), "--loop", "false", *bus.client_args()],
                          capture_output=True, text=True, timeout=60)
    assert play.returncode == 0, play.stderr
    got = images.wait_count(5, timeout=5)  # play starts when a subscriber matches: nothing lost
    for m in got:
        assert (m.width, m.height, m.fx) == (64, 48, 60.0)
        assert any(np.array_equal(np.asarray(m.to_array()), px) for px in pixels)
    arrived = [next(k for k, px in enumerate(pixels) if np.array_equal(np.asarray(m.to_array()), px)) for m in got]
    assert arrived == [0, 1, 2, 3, 4]  # in order, to the end, once


def test_play_and_rec_source_refuse_a_missing_recording(tmp_path) -> None:
    for cmd in ([*KAGAMI, "depth", "play", str(tmp_path / "nope")],
                [sys.executable, "-m", "kagami.perception", "--body", f"depth:rec:{tmp_path / 'nope'}", "--head",
                 "none", "--connect", "tcp/127.0.0.1:1", "--listen", "tcp/127.0.0.1:0"]):
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        text = out.stdout + out.stderr
        assert out.returncode == 2 and "cannot read depth recording" in text and "Traceback" not in text, text


def _camera_snippet() -> str:
    import re

    from support.harness import REPO_ROOT

    text = (REPO_ROOT / "services" / "perception" / "README.md").read_text()
    section = text.split("**Any other depth camera**", 1)[1].split("\n### ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1 and "tcp/127.0.0.1:7447" in blocks[0]
    return blocks[0]


def test_readme_camera_snippet_feeds_the_detector(bus, start_service, tmp_path) -> None:
    start_service("perception", "--body", "depth", "--head", "none")
    script = tmp_path / "my_camera.py"
    script.write_text(_camera_snippet().replace("tcp/127.0.0.1:7447", bus.endpoint))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    hl = health(bus, lambda x: x.counters.get("depth_frames", 0) >= 1)
    assert hl.counters["depth_no_person"] >= 1 and "nobody" in hl.message  # a flat wall: nobody in view


def test_perception_replays_a_recording_and_detects_it(bus, start_service, frames, tmp_path) -> None:
    from kagami.perception.depthmsg import depth_pixels
    from kagami.perception.depthrecord import RecordingWriter

    writer = RecordingWriter(tmp_path / "rec")
    for f in frames:
        writer.add(depth_pixels(f.depth, "16UC1"), f.intrinsics, f.t)
    writer.close()
    human = bus.collect("human/keypoints", BodyKeypoints)
    start_service("perception", "--body", f"depth:rec:{tmp_path / 'rec'}", "--head", "none")
    got = human.wait_count(3, timeout=30)  # looped: the 4 frames play again and again
    world = np.array([f.keypoints_world for f in frames])
    for m in got:
        assert m.names == list(HUMAN_KEYPOINTS)
        err = np.linalg.norm(world - np.array(m.points), axis=2).mean(axis=1).min()
        assert err < 0.08, err  # one of the recorded poses, in the human frame
    hl = health(bus, lambda x: x.counters.get("depth_frames_detected", 0) >= 3)
    assert hl.message.startswith("body depth:rec:") and hl.message.endswith("rec: person detected"), hl.message
