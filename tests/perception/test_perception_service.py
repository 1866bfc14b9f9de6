"""Contract tests: the real perception service on a real Zenoh bus (loopback)."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from kagami.perception import bvh
from kagami.protocol import BodyKeypoints, HeadPose, ServiceHealth, SourceControl
from support.harness import REPO_ROOT as REPO, shared_data

RIGHT_WRIST, RIGHT_SHOULDER = bvh.DESCRIPTORS.index("right_wrist"), bvh.DESCRIPTORS.index("right_shoulder")


def periods(msgs) -> np.ndarray:
    stamps = np.array([m.header.stamp_ns for m in msgs], float) / 1e9
    return np.diff(stamps)


def assert_rate(msgs, hz: float, window_s: float) -> None:
    assert len(msgs) >= 0.6 * hz * window_s, f"{len(msgs)} messages in {window_s} s at {hz} Hz"
    assert np.median(periods(msgs)) == pytest.approx(1.0 / hz, rel=0.1)


def health(bus, service="perception", timeout=10.0, pred=lambda h: True) -> ServiceHealth:
    col = bus.collect(f"health/{service}", ServiceHealth)
    return col.wait_for(pred, timeout)


def test_synthetic_default_publishes_body_at_14hz_and_head_at_20hz(bus, start_service):
    body = bus.collect("human/keypoints", BodyKeypoints)
    head = bus.collect("human/head", HeadPose)
    start_service("perception")
    body.wait_count(3, timeout=15)
    head.wait_count(3, timeout=15)
    body.clear()
    head.clear()
    time.sleep(3.0)
    b, h = list(body.messages), list(head.messages)
    assert_rate(b, 14.0, 3.0)
    assert_rate(h, 20.0, 3.0)
    m = b[-1]
    assert m.names == list(bvh.DESCRIPTORS) and m.frame == "human" and m.confidence == [1.0] * 9
    pts = np.array(m.points)
    assert 1.4 < pts[0, 2] < 1.8 and pts[2, 1] > 0 > pts[3, 1]  # head height; left shoulder on +y
    assert all(x.tracked for x in h) and np.ptp([x.pan for x in h]) > 0.0
    assert [x.header.seq for x in b] == sorted(x.header.seq for x in b)
    assert bus.node.metrics.get("decode_errors") == 0  # every message decoded and validated
    hl = health(bus, pred=lambda x: x.counters.get("body_frames", 0) > 0)
    assert hl.state == "ok" and "body synthetic playing" in hl.message and "head synthetic" in hl.message


def test_bvh_clip_plays_once_with_known_positions(bus, start_service, tmp_path, bandai_tpose):
    path = tmp_path / "tpose.bvh"
    bvh.save_bvh(bandai_tpose(yaw_deg=70.0, shift=(120.0, -30.0), frames=31), path)  # 1 s at 30 fps
    body = bus.collect("human/keypoints", BodyKeypoints)
    start_service("perception", "--body", f"bvh:{path}", "--head", "none", "--loop", "false")
    body.wait_count(3, timeout=15)
    n, deadline = -1, time.monotonic() + 20
    while len(body.messages) != n and time.monotonic() < deadline:  # until nothing new for 1 s
        n = len(body.messages)
        time.sleep(1.0)
    assert len(body.messages) == n, "still publishing after the end of a play-once clip"
    span = (body.messages[-1].header.stamp_ns - body.messages[0].header.stamp_ns) / 1e9
    assert span <= 1.05  # a 1 s clip: ticks from t = 0 to t = 1 s (stamps jitter a little), then silence
    assert n >= 8  # 15 frames at 14 Hz; a loaded machine may skip a few ticks
    pts = np.array(body.messages[-1].points)
    np.testing.assert_allclose(pts[bvh.DESCRIPTORS.index("waist")], [0.0, 0.0, 0.95], atol=1e-6)
    np.testing.assert_allclose(pts[bvh.DESCRIPTORS.index("right_wrist")], [0.0, -0.70, 1.40], atol=1e-6)


def test_real_bvh_clip_with_sensor_model(bus, start_service):
    clip = shared_data("mocap", "bandai_namco", "dataset-2_raise-up-right-hand_normal_001.bvh")
    body = bus.collect("human/keypoints", BodyKeypoints)
    start_service("perception", "--body", f"bvh:{clip}", "--head", "none", "--noise-m", "0.01",
                  "--point-dropout", "0.2", "--dropout", "0.1", "--seed", "4")
    msgs = body.wait_count(30, timeout=20)
    conf = np.array([m.confidence for m in msgs])
    assert 0.05 < (conf == 0).mean() < 0.4  # point dropouts are flagged
    rise = [np.array(m.points)[RIGHT_WRIST, 2] - np.array(m.points)[RIGHT_SHOULDER, 2] for m in msgs]
    assert max(rise) > 0.1  # the right hand goes up above the shoulder
    hl = health(bus, pred=lambda x: x.counters.get("sensor_frames_dropped", 0) > 0, timeout=15)
    assert hl.counters["sensor_points_dropped"] > 0


def test_control_starts_stops_and_switches_sources(bus, start_service, tmp_path, bandai_tpose):
    bvh.save_bvh(bandai_tpose(frames=31), tmp_path / "t.bvh")
    body = bus.collect("human/keypoints", BodyKeypoints)
    proc = start_service("perception", "--autostart", "false", "--head", "none", "--clip-dir", str(tmp_path))
    ctl = bus.publisher("perception/control", SourceControl)
    assert ctl.wait_matched(10)
    time.sleep(1.0)
    assert body.messages == []  # not started yet

    def send(**kw) -> None:
        ctl.put(SourceControl(header=ctl.header(), **kw))

    send(action="start", source="synthetic", item="wave")
    m = body.wait_for(timeout=10)
    time.sleep(0.5)
    m = body.messages[-1]
    assert np.array(m.points)[RIGHT_WRIST, 2] > np.array(m.points)[RIGHT_SHOULDER, 2]  # waving
    send(action="stop")
    time.sleep(0.5)
    n = len(body.messages)
    time.sleep(0.8)
    assert len(body.messages) == n  # stopped: nothing published
    send(action="start", source="bvh", item="t.bvh@15")
    m = body.wait_for(lambda x: abs(x.points[bvh.DESCRIPTORS.index("waist")][2] - 0.95) < 1e-6, timeout=10)
    # bad requests are rejected, counted, and leave the stream playing
    send(action="start", source="bvh", item="../../etc/passwd.bvh")
    send(action="start", source="synthetic", item="moonwalk")
    bus.put_raw("perception/control", b"\xff\x00 not a message")
    hl = health(bus, pred=lambda x: x.counters.get("control_rejected", 0) >= 2, timeout=15)
    assert hl.counters.get("decode_errors", 0) >= 1
    body.clear()
    body.wait_count(3, timeout=10)
    assert proc.proc.poll() is None
    assert proc.stop() == 0


def test_stale_or_out_of_order_control_is_ignored(bus, start_service):
    from kagami.protocol import Header

    body = bus.collect("human/keypoints", BodyKeypoints)
    start_service("perception", "--head", "none")
    ctl = bus.publisher("perception/control", SourceControl)
    assert ctl.wait_matched(10)
    body.wait_count(2, timeout=15)
    old = ctl.header()
    stale = Header(source=old.source, seq=old.seq + 100, stamp_ns=old.stamp_ns,
                   wall_ns=old.wall_ns - 60 * 10**9)
    ctl.put(SourceControl(header=stale, action="stop"))
    hl = health(bus, pred=lambda x: x.counters.get("control_stale", 0) >= 1, timeout=15)
    assert hl.counters["control_stale"] == 1
    body.clear()
    body.wait_count(3, timeout=10)  # still publishing


@pytest.mark.parametrize("args,needle", [
    (["--body", "bvh:no/such/clip.bvh"], "does not exist"),
    (["--head", "video:no/such/video.mp4"], "does not exist"),
    (["--body", "bvh:{garbage}"], "MOTION"),
    (["--head", "video:{garbage}"], "cannot read video"),
    (["--head", "camera:97"], "cannot open camera 97"),
])
def test_bad_source_gives_clear_error_and_exit_code_2(bus, start_service, tmp_path, args, needle):
    garbage = tmp_path / "garbage.bin"
    garbage.write_bytes(b"this is neither a BVH file nor a video\n" * 10)
    args = [a.replace("{garbage}", str(garbage)) for a in args]
    proc = start_service("perception", *args, wait=False)
    assert proc.proc.wait(timeout=30) == 2
    assert needle in proc.output()


@pytest.mark.parametrize("args,needle", [
    (["--body", "kinect"], "unknown body source"), (["--noise-m", "-1"], "noise_m"),
    (["--pan-sign", "2"], "pan_sign"), (["--body-rate-hz", "0"], "must be positive"),
    (["wobble"], "unknown source word")])
def test_bad_options_exit_2_in_process(bus, capfd, args, needle):
    from kagami.perception.service import main

    assert main([*bus.client_args(), "--service-id", "perception-bad", *args]) == 2
    out = capfd.readouterr()
    assert needle in out.out + out.err


def make_video(path, frames: int = 60, fps: float = 20.0, dx_per_frame: float = 1.5, blank_after: int = 0) -> None:
    """A real photograph drifting right; gray frames (no face) from ``blank_after`` on, if set."""
    cv2 = pytest.importorskip("cv2")
    img = cv2.imread(str(shared_data("faces", "skimage_astronaut.png")))
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (640, 480))
    assert out.isOpened()
    for k in range(frames):
        M = np.float32([[1, 0, 64 + dx_per_frame * k], [0, 1, -16]])
        frame = cv2.warpAffine(img, M, (640, 480), borderMode=cv2.BORDER_REPLICATE)
        if blank_after and k >= blank_after:
            frame[:] = 110
        out.write(frame)
    out.release()


def test_video_head_source_tracks_the_face_at_20hz(bus, start_service, tmp_path):
    video = tmp_path / "face.avi"
    make_video(video, frames=80)  # 4 s, the face drifting right by 1.5 px per frame
    head = bus.collect("human/head", HeadPose)
    proc = start_service("perception", "--body", "none", "--head", f"video:{video}", "--loop", "false")
    head.wait_count(5, timeout=15)
    time.sleep(2.5)
    msgs = list(head.messages)
    assert_rate(msgs[1:], 20.0, 2.0)
    assert all(m.tracked for m in msgs)
    assert msgs[-1].pan > 0.05  # the face moved right: pan > 0 (operator's left)
    assert abs(msgs[-1].tilt) < 0.02
    assert proc.stop() == 0  # SIGTERM: clean exit, video released after the loops stopped


def test_face_leaving_the_video_is_reported_lost_and_health_degraded(bus, start_service, tmp_path):
    video = tmp_path / "leave.avi"
    make_video(video, frames=200, blank_after=30)  # 1.5 s with a face, then 8.5 s without
    head = bus.collect("human/head", HeadPose)
    start_service("perception", "--body", "none", "--head", f"video:{video}")
    lost = head.wait_for(lambda m: not m.tracked, timeout=20)
    tracked = [m for m in head.messages if m.tracked]
    assert tracked and tracked[-1].pan > 0.0
    assert (lost.pan, lost.tilt) == (tracked[-1].pan, tracked[-1].tilt)  # repeated, not made up
    hl = health(bus, pred=lambda x: x.state == "degraded", timeout=15)
    assert "face lost" in hl.message and hl.counters["head_untracked"] > 0


def test_headpose_cli_prints_csv_and_bench_line(tmp_path):
    video = tmp_path / "face.avi"
    make_video(video, frames=30)
    r = subprocess.run([sys.executable, "-m", "kagami.cli", "headpose", str(video)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0] == "time,pan,tilt,tracked"
    rows = [ln.split(",") for ln in lines[1:-1]]
    assert len(rows) == 30 and all(len(x) == 4 for x in rows)
    assert float(rows[1][0]) == pytest.approx(0.05) and rows[-1][3] == "1"
    assert float(rows[-1][1]) == pytest.approx(np.arctan(29 * 1.5 / 640), abs=0.015)
    assert lines[-1].startswith("BENCH headpose frames=30 tracked=30 fps=")
    bad = subprocess.run([sys.executable, "-m", "kagami.cli", "headpose", str(tmp_path / "none.mp4")],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "does not exist" in bad.stderr


def test_readme_external_publisher_example_is_valid_body_keypoints(bus):
    example = REPO / "services" / "perception" / "examples" / "publish_keypoints.py"
    body = bus.collect("human/keypoints", BodyKeypoints)
    proc = subprocess.Popen([sys.executable, str(example), "--connect", bus.endpoint, "--robot", bus.robot,
                             "--seconds", "3"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        msgs = body.wait_count(10, timeout=20)  # decoded and validated by the bus
        assert msgs[-1].names == list(bvh.DESCRIPTORS) and msgs[-1].frame == "human"
        assert bus.node.metrics.get("decode_errors") == 0
    finally:
        proc.kill()
        proc.wait(10)
