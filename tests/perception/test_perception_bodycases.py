"""The body detector's hard cases, by property, on real renders of the simulated ToF camera edited
the way a room would: furniture touching the person (with and without a background model), a
second person in view, a foot stepped towards the camera, the background model's own rules."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.perception.background import BackgroundConfig, BackgroundModel, learnt
from kagami.perception.bodydetect import INDEX, detect_body
from kagami.perception.bodyscore import Score
from kagami.perception.bodytrack import BodyTracker
from kagami.perception.depthsim import DepthFrame, render_clip, render_synthetic
from kagami.perception.segment import clean_depth, foreground, segment_person
from support.harness import shared_data

WALL_M = 3.6
"""Everything nearer than this in the simulated room is the person or the floor."""


@pytest.fixture(scope="module")
def idle() -> list[DepthFrame]:
    return list(render_synthetic(1.0, gesture="idle", noise="default", seed=5, rate_hz=4.0))


def wrist_errors(det, f: DepthFrame) -> list[float]:
    return [float(np.linalg.norm(det.points[INDEX[n]] - f.keypoints_cam[INDEX[n]]))
            for n in ("left_wrist", "right_wrist") if det.confidence[INDEX[n]] > 0]


def person_mask(f: DepthFrame) -> np.ndarray:
    seg = segment_person(f.depth, f.intrinsics)
    assert seg.found, seg.reason
    return seg.mask


def with_chair(f: DepthFrame, depth: np.ndarray) -> tuple[np.ndarray, tuple[slice, slice]]:
    """A chair back (a box 0.45 m wide, from the hips to the floor) at the person's depth, touching
    their silhouette on the image right: (the edited depth, the chair's pixels)."""
    mask = person_mask(f)
    vs, us = np.nonzero(mask)
    s = f.intrinsics.fx / float(np.median(f.depth[mask]))
    hip_v = int(round(f.keypoints_px[INDEX["waist"], 1]))
    u0 = int(us[(vs > hip_v) & (vs < hip_v + 20)].max()) + 1
    box = (slice(hip_v, int(vs.max()) - 4), slice(u0, min(u0 + int(0.45 * s), depth.shape[1])))
    out = depth.copy()
    chair = np.zeros_like(mask)
    chair[box] = True
    chair &= ~mask  # behind the person where they overlap
    out[chair] = float(np.median(f.depth[mask])) + 0.05
    return out, box


def empty_room(f: DepthFrame) -> np.ndarray:
    """The room of a frame with the person's pixels unknown (0): what a camera learns before they step in."""
    return np.where(person_mask(f), 0.0, f.depth).astype(np.float32)


def test_a_chair_touching_the_person_joins_the_silhouette_without_a_background_model(idle) -> None:
    f = idle[0]
    depth, box = with_chair(f, f.depth)
    seg = segment_person(depth, f.intrinsics)
    assert seg.found and seg.mask[box].mean() > 0.8  # the stated limitation of the plain rule
    assert not person_mask(f)[box].any()


def test_a_background_model_of_the_empty_scene_removes_the_chair_and_keeps_the_hands(idle) -> None:
    model = BackgroundModel(BackgroundConfig(learn_frames=3))
    rng = np.random.default_rng(0)
    for f in idle[:3]:  # the empty room with the chair, a few noisy looks
        room, _ = with_chair(f, empty_room(f))
        model.update(clean_depth(room + rng.normal(0.0, 0.005, room.shape).astype(np.float32) * (room > 0)))
    assert model.ready
    for f in idle:
        depth, box = with_chair(f, f.depth)
        det = detect_body(depth, f.intrinsics, background=model.background)
        assert det.silhouette is not None and (det.silhouette[box] & ~person_mask(f)[box]).mean() < 0.05
        assert det.both_hands and max(wrist_errors(det, f)) < 0.10, wrist_errors(det, f)
        model.update(clean_depth(depth), det.silhouette)


def test_of_two_people_the_one_at_the_centre_is_the_demonstrator(idle) -> None:
    """A second person (the same body, 0.6 m farther back) at the image's left edge, not overlapping
    its central third, is ignored; the centre one's keypoints are found where they are."""
    f = idle[0]
    mask = person_mask(f)
    vs, us = np.nonzero(mask)
    shift = -int(us.min())  # the copy's right edge ends well left of the central third
    assert us.max() + shift < f.depth.shape[1] / 3
    depth = f.depth.copy()
    depth[vs, us + shift] = f.depth[vs, us] + 0.6
    det = detect_body(depth, f.intrinsics)
    assert det.reason == ""
    sil = det.silhouette
    assert sil is not None and not sil[:, : int(us.max() + shift) + 1].any()
    head = det.point("head")
    assert head is not None and np.linalg.norm(head - f.keypoints_cam[INDEX["head"]]) < 0.10
    assert det.both_hands and max(wrist_errors(det, f)) < 0.10


def test_a_foot_stepped_towards_the_camera_is_no_hand(idle) -> None:
    """A blob 0.3 m nearer than the torso at the feet (a foot forward) is out of the arms' reach."""
    f = idle[0]
    mask = person_mask(f)
    vs, us = np.nonzero(mask)
    z = float(np.median(f.depth[mask]))
    foot = mask.copy()
    foot[: int(vs.max()) - 12] = False
    depth = np.where(foot, z - 0.3, f.depth).astype(np.float32)
    det = detect_body(depth, f.intrinsics)
    assert det.both_hands and max(wrist_errors(det, f)) < 0.10
    assert "closest" not in det.hand_source


def test_background_learning_is_a_per_pixel_median_and_the_person_is_never_learnt() -> None:
    frames = np.array([[[2.0, 0.0, 3.0]], [[2.2, 0.0, 0.0]], [[9.0, 1.0, 0.0]]], np.float32)
    assert np.allclose(learnt(frames), [[2.2, 0.0, 0.0]])  # median; unknown where under half saw a return
    model = BackgroundModel(BackgroundConfig(learn_frames=1, step_m=0.01, guard_px=0))
    assert model.background is None and model.foreground(np.ones((2, 2), np.float32)).all()
    model.update(np.full((2, 2), 3.0, np.float32))
    person = np.array([[True, False], [False, False]])
    frame = np.array([[1.0, 1.0], [3.5, 0.0]], np.float32)
    model.update(frame, person)
    bg = model.background
    assert bg[0, 0] == 3.0  # the person's pixel is not learnt
    assert bg[0, 1] == pytest.approx(2.99) and bg[1, 0] == pytest.approx(3.01)  # one step towards the frame
    assert bg[1, 1] == 3.0  # no return: nothing learnt
    fg = model.foreground(np.array([[2.85, 2.95], [0.0, 1.0]], np.float32))
    assert fg.tolist() == [[True, False], [False, True]]
    assert foreground(np.ones((1, 2), np.float32), np.array([[np.nan, 0.0]], np.float32), 0.1).all()  # unknown
    model.update(np.ones((3, 3), np.float32))  # another camera size: learning restarts
    assert model.ready and model.background.shape == (3, 3)
    with pytest.raises(ValueError):
        BackgroundModel(BackgroundConfig(learn_frames=0))


def test_a_background_of_the_wrong_size_is_a_reason_not_a_crash(idle) -> None:
    f = idle[0]
    det = detect_body(f.depth, f.intrinsics, background=np.zeros((10, 10), np.float32))
    assert "background model" in det.reason and not det.found.any()


def test_bandai_arms_against_the_body_are_found() -> None:
    """The Bandai skeletons (0.20 m between the shoulder joints, arms hanging against the body) were
    the weak case: both hands in most frames, near the truth."""
    path = shared_data("mocap", "bandai_namco", "dataset-2_wave-right-hand_normal_001.bvh")
    score, tracker = Score(), BodyTracker()
    for f in render_clip(path, noise="default", n=20, rate_hz=10.0):
        score.add(tracker.update(detect_body(f.depth, f.intrinsics), f.t), f.keypoints_cam)
    assert score.detected_pct >= 80.0, score.line()
    assert score.pct("hand", 50) < 0.06e3 and score.swaps == 0, score.line()


def stream_messages(frames_depths):
    """(frame, depth) pairs as the DepthImage messages of one camera, in order."""
    from dataclasses import replace

    from kagami.perception.depthmsg import depth_image
    from kagami.runtime.node import new_header

    return [depth_image(replace(f, depth=d.astype(np.float32)), new_header("test-camera", i + 1))
            for i, (f, d) in enumerate(frames_depths)]


def stream_wrist_errors(stream, msg, f) -> list[float]:
    out = stream.process(msg, msg.header.wall_ns)
    assert out is not None, stream.reason
    pts = dict(zip(out.names, out.camera))
    return [float(np.linalg.norm(pts[n] - f.keypoints_cam[INDEX[n]])) for n in ("left_wrist", "right_wrist")]


def test_the_depth_stream_never_learns_a_person_in_view_while_it_learns(idle) -> None:
    """--depth-background-frames with the operator in view from the first frame: the learnt
    background leaves their pixels unknown (foreground), so they are still found afterwards."""
    from kagami.perception.depthbody import DepthBodyStream, DepthMount

    stream = DepthBodyStream(DepthMount(depth_background_frames=3, depth_max_age_s=0))
    msgs = stream_messages([(f, f.depth) for f in idle] * 2)
    for msg, f in zip(msgs, idle * 2):
        assert max(stream_wrist_errors(stream, msg, f)) < 0.10
    bg = stream.background
    assert bg is not None and bg.ready
    assert (bg.background[person_mask(idle[0])] == 0).mean() > 0.9  # the person stayed unknown


def test_the_depth_stream_learns_the_empty_room_and_then_drops_the_chair(idle) -> None:
    from kagami.perception.depthbody import DepthBodyStream, DepthMount

    stream = DepthBodyStream(DepthMount(depth_background_frames=3, depth_max_age_s=0))
    room = [(f, with_chair(f, empty_room(f))[0]) for f in idle[:3]]
    scene = [(f, with_chair(f, f.depth)[0]) for f in idle]
    msgs = stream_messages(room + scene)
    for msg in msgs[:3]:  # the plain rule takes the chair for a torso (no hands): not kept out of learning
        out = stream.process(msg, msg.header.wall_ns)
        assert out is None or not {"left_wrist", "right_wrist"} & set(out.names)
    assert stream.background is not None and stream.background.ready
    for msg, f in zip(msgs[3:], idle):
        assert max(stream_wrist_errors(stream, msg, f)) < 0.10
    _, box = with_chair(idle[0], idle[0].depth)
    assert (stream.background.background[box] > 0).mean() > 0.8  # the chair is background


def test_depth_background_frames_must_not_be_negative() -> None:
    from kagami.perception.depthbody import DepthMount

    with pytest.raises(ValueError, match="depth-background-frames"):
        DepthMount(depth_background_frames=-1)
