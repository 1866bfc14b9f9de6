"""The console's live depth view: the pure drawing (known keypoint -> known pixel, colours, no
return black), the frame/keypoint pairing, and the console process showing frames from a real bus."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.console.depthfeed import DepthFeed
from kagami.console.depthview import LEFT, RIGHT, Camera, colorize, depth_view, metres, project, stride_for
from kagami.protocol import HUMAN_KEYPOINTS, BodyKeypoints, DepthImage, Header, ServiceHealth, Trace

CAM = Camera(fx=260.0, fy=260.0, cx=159.5, cy=119.5)


def hdr(source: str = "cam", seq: int = 1, origin: Trace | None = None) -> Header:
    return Header(source=source, seq=seq, stamp_ns=seq, wall_ns=seq, origin=origin)


def wall(z: float = 2.5, shape: tuple[int, int] = (240, 320)) -> np.ndarray:
    return np.full(shape, z, np.float32)


def point_at(u: float, v: float, z: float, cam: Camera = CAM) -> list[float]:
    """The optical-frame point seen at pixel (u, v) at depth z (the inverse of the projection)."""
    return [(u - cam.cx) * z / cam.fx, (v - cam.cy) * z / cam.fy, z]


def test_a_known_keypoint_lands_on_its_pixel_at_full_and_half_size() -> None:
    p = point_at(200.0, 60.0, 2.0)
    assert project([p], [1.0], CAM) == [pytest.approx((200.0, 60.0))]
    (u, v), = project([p], [1.0], CAM, stride=2)
    assert (u, v) == pytest.approx((99.75, 29.75))  # pixel 200 covers picture pixels 100 - 0.25
    pic = depth_view(wall(), CAM, names=("left_wrist",), points=[p], confidence=[1.0], max_width=160)
    assert pic.shape == (120, 160, 3) and pic.dtype == np.uint8
    assert tuple(pic[30, 100]) == LEFT  # the disc's centre pixel has the left side's colour
    assert tuple(pic[30, 110]) != LEFT  # and it is small


def test_confidence_zero_and_points_behind_the_camera_are_not_drawn() -> None:
    p = point_at(100.0, 100.0, 2.0)
    assert project([p, p, [0.1, 0.1, -1.0]], [0.0, 0.5, 1.0], CAM) == [None, pytest.approx((100.0, 100.0)), None]
    plain = depth_view(wall(), CAM)
    hidden = depth_view(wall(), CAM, names=("right_wrist",), points=[p], confidence=[0.0])
    assert np.array_equal(plain, hidden)
    shown = depth_view(wall(), CAM, names=("right_wrist",), points=[p], confidence=[0.7], max_width=320)
    assert tuple(shown[100, 100]) == RIGHT


def test_keypoints_outside_the_picture_are_clipped_not_an_error() -> None:
    p = point_at(-40.0, 500.0, 2.0)
    pic = depth_view(wall(), CAM, names=("head", "neck"), points=[p, point_at(10.0, 10.0, 2.0)],
                     confidence=[1.0, 1.0])
    assert pic.shape == (120, 160, 3)


def test_colours_go_from_near_red_to_far_blue_and_no_return_is_black() -> None:
    d = np.array([[0.5, 4.5, 0.0, 9.0]], np.float32)
    rgb = colorize(d, 0.5, 4.5)
    assert rgb[0, 0, 0] > 200 and rgb[0, 0, 2] < 80  # near: red
    assert rgb[0, 1, 2] > 200 and rgb[0, 1, 0] < 80  # far: blue
    assert not rgb[0, 2].any() and not rgb[0, 3].any()  # no return, out of range: black
    mm = np.array([[0, 2500]], np.uint16)
    assert metres(mm).tolist() == [[0.0, 2.5]]
    assert metres(np.array([[np.nan, -1.0, 1.0]], np.float32)).tolist() == [[0.0, 0.0, 1.0]]
    with pytest.raises(ValueError):
        colorize(d, 2.0, 1.0)
    with pytest.raises(ValueError):
        depth_view(np.zeros((0, 0), np.float32), CAM)


def test_stride_brings_the_width_to_at_most_the_maximum() -> None:
    assert [stride_for(w, 160) for w in (160, 161, 320, 640, 100)] == [1, 2, 2, 4, 1]
    with pytest.raises(ValueError):
        stride_for(320, 0)


def image(seq: int, source: str = "cam") -> DepthImage:
    return DepthImage.from_array(hdr(source, seq), wall(), fx=CAM.fx, fy=CAM.fy, cx=CAM.cx, cy=CAM.cy)


def keypoints_of(img: DepthImage, seq: int = 100) -> BodyKeypoints:
    trace = img.header.trace()
    n = len(HUMAN_KEYPOINTS)
    return BodyKeypoints(header=hdr("perception", seq, origin=trace), names=list(HUMAN_KEYPOINTS),
                         points=[point_at(160.0, 120.0, 2.0)] * n, confidence=[1.0] * n, frame="depth_camera")


def test_feed_draws_the_frame_its_keypoints_belong_to_and_nothing_twice() -> None:
    feed = DepthFeed(keep=4, max_lag_s=0.5, stale_s=2.0)
    assert feed.pick(0.0) is None and not feed.seen(0.0)
    first = image(1)
    feed.on_image(first, now=0.0)
    pick = feed.pick(0.01)
    assert pick is not None and pick.image is first and pick.keypoints is None
    assert feed.pick(0.02) is None  # nothing new
    feed.on_image(image(2), now=0.033)
    feed.on_keypoints(keypoints_of(first), now=0.04)  # the detector is one frame behind
    pick = feed.pick(0.05)
    assert pick is not None and pick.image is first and pick.keypoints is not None
    assert feed.pick(0.06) is None
    for k in range(3, 30):  # the detector stopped: after max_lag_s the newest frame is shown alone
        feed.on_image(image(k), now=0.033 * (k - 1))
    pick = feed.pick(1.0)
    assert pick is not None and pick.image.header.seq == 29 and pick.keypoints is None
    assert feed.seen(1.0) and not feed.seen(4.0) and feed.pick(4.0) is None  # stale: no camera
    feed.on_keypoints(BodyKeypoints(header=hdr("x", 1), names=["head"], points=[[0, 0, 1]], confidence=[1.0]))
    assert feed.keypoint_sets == 1  # keypoints without an origin are not paired with anything
    assert feed.frames == 29 and len(feed._images) == 4


@pytest.mark.timeout(180)
def test_console_shows_depth_frames_from_the_bus_and_says_no_camera_without(bus, start_console) -> None:
    health = bus.collect("health/console", ServiceHealth)
    proc, _ = start_console("--profile", "none", "--depth-hz", "10")
    health.wait_for(lambda h: h.state == "ok", timeout=30)
    assert health.messages[-1].counters.get("depth_views", 0) == 0  # nothing drawn without frames
    pub = bus.publisher("sensor/depth", DepthImage)
    kpub = bus.publisher("perception/depth/keypoints", BodyKeypoints)
    assert pub.wait_matched(10) and kpub.wait_matched(10)
    seq = 1
    for _ in range(60):  # a put can be lost while routes settle: keep sending frames until drawn
        img = image(seq)
        pub.put(img)
        kpub.put(keypoints_of(img, seq))
        seq += 1
        try:
            h = health.wait_for(lambda m: m.counters.get("depth_views", 0) >= 2
                                and m.counters.get("depth_keypoint_sets", 0) >= 1, timeout=0.5)
            break
        except TimeoutError:
            continue
    else:
        raise AssertionError(f"no depth view drawn: {health.messages[-1].counters if health.messages else None}")
    assert h.counters.get("depth_frames", 0) >= 2
    assert proc.stop() == 0
    assert "Traceback" not in proc.output()


def test_bad_depth_view_options_are_a_usage_error(bus) -> None:
    from support.harness import ServiceProcess
    proc = ServiceProcess(bus, "console", ["--profile", "none", "--port", "0", "--depth-hz", "30"])
    assert proc.proc.wait(60) == 2
    assert "--depth-hz must be at most 10" in proc.output()
