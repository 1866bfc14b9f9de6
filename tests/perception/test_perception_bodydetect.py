"""The Section III body detector on the simulated time-of-flight camera (pure functions, real renders).

Bounds here are generous behaviour checks (a hand found near the truth, no left/right exchange,
bad input handled); the accuracy numbers are measured by ``bench/depth.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from kagami.perception.bodydetect import INDEX, BodyDetection, detect_body
from kagami.perception.bodyscore import Score, is_swap
from kagami.perception.bodytrack import BodyTracker
from kagami.perception.depthsim import DepthFrame, render_clip, render_synthetic
from kagami.perception.segment import segment_person
from support.harness import shared_data

HAND_TOL_M = 0.10
"""A hand counts as found near the truth within this 3-D distance (issue target p95: 100 mm)."""


@pytest.fixture(scope="module")
def wave() -> list[DepthFrame]:
    """Two seconds of the demonstrator waving (right hand up), default ToF noise, 15 Hz."""
    return list(render_synthetic(2.0, gesture="wave", noise="default", seed=1, rate_hz=15.0))


@pytest.fixture(scope="module")
def gestures() -> list[DepthFrame]:
    """Two frames in the middle of each gesture of the demonstrator's cycle (4 s each, blended over the first 1 s)."""
    frames = list(render_synthetic(24.0, noise="default", seed=2, rate_hz=1.0))
    return [f for f in frames if f.t % 4.0 in (2.0, 3.0)]


def hand_errors(det: BodyDetection, frame: DepthFrame) -> list[float]:
    return [float(np.linalg.norm(det.points[INDEX[n]] - frame.keypoints_cam[INDEX[n]]))
            for n in ("left_wrist", "right_wrist") if det.confidence[INDEX[n]] > 0]


def test_the_person_s_left_is_on_the_image_right(wave: list[DepthFrame]) -> None:
    """The camera faces the person: their left shoulder projects right of their right shoulder."""
    f = wave[0]
    px = f.keypoints_px
    assert px[INDEX["left_shoulder"], 0] > px[INDEX["right_shoulder"], 0]
    det = detect_body(f.depth, f.intrinsics)
    assert det.point("left_shoulder")[0] > det.point("right_shoulder")[0]


def test_segmentation_finds_the_person_and_not_the_room(wave: list[DepthFrame]) -> None:
    f = wave[0]
    seg = segment_person(f.depth, f.intrinsics)
    assert seg.found, seg.reason
    for name in ("head", "neck", "waist"):
        u, v = np.round(f.keypoints_px[INDEX[name]]).astype(int)
        assert seg.mask[v, u], name
    assert not seg.mask[:, :20].any() and not seg.mask[:, -20:].any()  # the wall and floor at the sides
    assert 2.2 < seg.median_m < 2.8


def test_wave_hands_near_the_truth_without_swaps(wave: list[DepthFrame]) -> None:
    tracker = BodyTracker()
    near, both, swaps = 0, 0, 0
    for f in wave:
        det = tracker.update(detect_body(f.depth, f.intrinsics), f.t)
        errs = hand_errors(det, f)
        both += det.both_hands
        near += det.both_hands and max(errs) < HAND_TOL_M
        swaps += is_swap(det, f.keypoints_cam)
        assert det.reason == ""
    assert swaps == 0
    assert both >= 0.8 * len(wave)
    assert near >= 0.6 * len(wave), f"{near}/{len(wave)} frames with both hands within {HAND_TOL_M} m"


def test_every_gesture_gives_a_person_with_torso_keypoints_near_the_truth(gestures: list[DepthFrame]) -> None:
    score = Score()
    for f in gestures:
        det = detect_body(f.depth, f.intrinsics)
        assert det.reason == "", f"t={f.t}: {det.reason}"
        assert np.all(det.confidence[[INDEX[n] for n in ("head", "neck", "left_shoulder", "right_shoulder",
                                                         "waist")]] > 0)
        assert not is_swap(det, f.keypoints_cam), f"t={f.t}"
        score.add(det, f.keypoints_cam)
    assert score.pct("shoulder", 50) < 100.0, score.line()
    assert score.detected_pct >= 50.0, score.line()


def test_a_hand_in_front_of_the_torso_is_found_as_the_closest_point() -> None:
    """Reaching forward: the hands are in front of the body, inside its silhouette."""
    frames = list(render_synthetic(1.0, gesture="reach_forward", noise="default", seed=3, rate_hz=3.0))
    for f in frames:
        det = detect_body(f.depth, f.intrinsics)
        assert det.hand_source == ("closest", "closest"), det.hand_source
        assert max(hand_errors(det, f)) < 0.15


@pytest.mark.parametrize("depth, why", [
    (np.zeros((0, 0), np.float32), "shape"),
    (np.zeros((240, 320), np.float32), "no depth returns"),
    (np.full((240, 320), np.nan, np.float32), "no depth returns"),
    (np.full((240, 320), 4.0, np.float32), "nobody in view"),
    (np.full((240, 320), 2.0, np.float32), "nobody in view"),
    (np.zeros((120, 160), np.float32), "intrinsics"),
    (np.zeros((240, 320, 3), np.float32), "shape"),
])
def test_bad_frames_give_no_keypoints_and_a_reason(wave: list[DepthFrame], depth: np.ndarray, why: str) -> None:
    det = detect_body(depth, wave[0].intrinsics)
    assert why in det.reason
    assert not det.found.any() and np.all(np.isnan(det.points))


def test_nan_and_inf_pixels_count_as_no_return(wave: list[DepthFrame]) -> None:
    f = wave[0]
    d = f.depth.copy()
    rng = np.random.default_rng(0)
    d[rng.random(d.shape) < 0.02] = np.nan
    d[rng.random(d.shape) < 0.01] = np.inf
    det = detect_body(d, f.intrinsics)
    assert det.reason == "" and det.found[INDEX["head"]]


def test_nobody_after_the_person_walks_out(wave: list[DepthFrame]) -> None:
    """The room without its person (everything nearer than the wall removed) is nobody."""
    f = wave[0]
    room = np.where(f.depth > 3.6, f.depth, 0.0).astype(np.float32)
    assert "nobody" in detect_body(room, f.intrinsics).reason


def _det(left: tuple[float, float, float] | None, right: tuple[float, float, float] | None) -> BodyDetection:
    pts = np.full((9, 3), np.nan)
    conf = np.zeros(9)
    for name, p in (("left_wrist", left), ("right_wrist", right)):
        if p is not None:
            pts[INDEX[name]], conf[INDEX[name]] = p, 0.9
    return BodyDetection(pts, conf)


def test_tracker_keeps_hands_on_their_sides_when_they_cross() -> None:
    """Hands crossing in front of the body (one above the other): a per-frame side rule exchanges
    them, the tracker does not."""
    tracker = BodyTracker()
    for k in range(21):
        x = 0.3 - 0.03 * k  # the true left hand moves from +0.3 to -0.3, the right one back
        true_left, true_right = (x, 0.0, 2.0), (-x, 0.15, 2.0)
        by_side = (true_left, true_right) if x >= 0 else (true_right, true_left)  # the image-side rule
        out = tracker.update(_det(*by_side), t=k / 30.0)
        assert np.allclose(out.point("left_wrist"), true_left)
        assert np.allclose(out.point("right_wrist"), true_right)


def test_tracker_never_fills_in_a_missing_hand() -> None:
    tracker = BodyTracker()
    tracker.update(_det((0.3, 0.0, 2.0), (-0.3, 0.0, 2.0)), 0.0)
    out = tracker.update(_det((0.3, 0.0, 2.0), None), 1 / 30)
    assert out.point("right_wrist") is None and out.confidence[INDEX["right_wrist"]] == 0


def test_shared_wave_clip_hands_near_the_truth() -> None:
    path = shared_data("mocap", "cmu", "141_16_wave_hello.bvh")
    tracker, score, near = BodyTracker(), Score(), 0
    frames = list(render_clip(path, fps=60.0, noise="default", rate_hz=10.0, n=20))
    for f in frames:
        det = tracker.update(detect_body(f.depth, f.intrinsics), f.t)
        score.add(det, f.keypoints_cam)
        near += det.both_hands and max(hand_errors(det, f)) < HAND_TOL_M
    assert score.swaps == 0, score.line()
    assert near >= 0.6 * len(frames), score.line()


def test_tracker_follows_hands_crossing_fast_at_one_height_by_their_motion() -> None:
    """Both hands at the same height and depth cross at 2 m/s: at the crossing the last positions
    cannot tell them apart, their predicted positions (constant velocity) can."""
    tracker = BodyTracker()
    for k in range(19):
        x = 0.3 - (2.0 / 30.0) * k + 0.01  # never exactly equal
        true_left, true_right = (x, 0.0, 2.0), (-x, 0.0, 2.0)
        by_side = (true_left, true_right) if x >= 0 else (true_right, true_left)
        out = tracker.update(_det(*by_side), t=k / 30.0)
        assert np.allclose(out.point("left_wrist"), true_left), k
        assert np.allclose(out.point("right_wrist"), true_right), k
        assert out.confidence[INDEX["left_wrist"]] == pytest.approx(0.9)  # moving fast is not a jump


def test_tracker_lowers_the_confidence_of_a_hand_that_jumps_against_its_motion() -> None:
    tracker = BodyTracker()
    for k in range(6):  # the right hand rises steadily at 1 m/s
        out = tracker.update(_det((0.3, 0.0, 2.0), (-0.3, -k / 30.0, 2.0)), t=k / 30.0)
    assert out.confidence[INDEX["right_wrist"]] == pytest.approx(0.9)
    out = tracker.update(_det((0.3, 0.0, 2.0), (-0.3, 0.5, 2.0)), t=6 / 30.0)  # 0.7 m off its path at once
    assert 0 < out.confidence[INDEX["right_wrist"]] < 0.9 and out.point("right_wrist")[1] == 0.5  # not moved
