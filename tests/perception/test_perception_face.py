"""Face tracker and Section VI head angles on real photographs (shifted and cropped frames)."""

from __future__ import annotations

import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from kagami.perception.face import (  # noqa: E402
    Box, FaceTracker, TrackerConfig, detect_faces, load_cascade, merge_boxes)
from kagami.perception.headpose import AngleConfig, HeadPoseEstimator, pan_tilt  # noqa: E402
from support.harness import shared_data  # noqa: E402

W, H = 640, 480


def photo(name: str) -> np.ndarray:
    img = cv2.imread(str(shared_data("faces", name)))
    assert img is not None, name
    return img


def shifted(img: np.ndarray, dx: float, dy: float, base=(64.0, -16.0), scale: float = 1.0) -> np.ndarray:
    """``img`` (scaled) placed in a 640x480 frame, translated by (dx, dy) pixels."""
    M = np.float32([[scale, 0, base[0] + dx], [0, scale, base[1] + dy]])
    return cv2.warpAffine(img, M, (W, H), borderMode=cv2.BORDER_REPLICATE)


def settle(est: HeadPoseEstimator, frame: np.ndarray, n: int = 8):
    for _ in range(n):
        s = est.update(frame)
    return s


def test_pan_tilt_is_atan_of_focal_normalised_displacement():
    ref = Box(100, 100, 50, 50)
    for dx, dy, f in [(30, 0, 600), (-45, 20, 800), (0, -70, 500), (200, 300, 640)]:
        pan, tilt = pan_tilt(ref.shifted(dx, dy), ref, f)
        assert pan == pytest.approx(math.atan(dx / f), abs=1e-12)
        assert tilt == pytest.approx(math.atan(-dy / f), abs=1e-12)  # image y down: up is tilt > 0
        pan2, tilt2 = pan_tilt(ref.shifted(dx, dy), ref, f, AngleConfig(pan_sign=-1.0, tilt_sign=-1.0))
        assert (pan2, tilt2) == pytest.approx((-pan, -tilt))


@pytest.mark.parametrize("name,scale,base", [("skimage_astronaut.png", 1.0, (64.0, -16.0)),
                                             ("fr_obama.jpg", 0.45, (110.0, 10.0))])
@pytest.mark.parametrize("dx,dy", [(40, 0), (-40, 0), (0, -30), (0, 30), (25, -25)])
def test_shifted_frames_give_pan_tilt_of_right_sign_and_size(name, scale, base, dx, dy):
    img = photo(name)
    est = HeadPoseEstimator()
    s0 = settle(est, shifted(img, 0, 0, base, scale), 3)
    assert s0.tracked and abs(s0.pan) < 0.012 and abs(s0.tilt) < 0.012  # detector jitter: a few pixels
    s = None
    for k in range(1, 6):  # move in steps, as a turning head does
        s = est.update(shifted(img, dx * k / 5, dy * k / 5, base, scale))
    s = settle(est, shifted(img, dx, dy, base, scale))
    assert s.tracked
    want_pan, want_tilt = math.atan(dx / W), math.atan(-dy / W)
    assert s.pan == pytest.approx(want_pan, abs=0.2 * abs(want_pan) + 0.012)
    assert s.tilt == pytest.approx(want_tilt, abs=0.2 * abs(want_tilt) + 0.012)
    for got, want in ((s.pan, want_pan), (s.tilt, want_tilt)):
        if want != 0:
            assert math.copysign(1, got) == math.copysign(1, want)


def test_cropped_windows_move_the_face_the_other_way():
    img = photo("fr_obama.jpg")  # 910 x 1137, face near (492, 245)
    est = HeadPoseEstimator(AngleConfig(focal_px=500.0))

    def crop(x0: int, y0: int) -> np.ndarray:
        return np.ascontiguousarray(img[y0:y0 + H, x0:x0 + W])

    settle(est, crop(130, 20), 3)
    s = settle(est, crop(170, 20))  # window moves right by 40 px: the face moves left
    assert s.tracked and s.pan == pytest.approx(math.atan(-40 / 500), abs=0.015)
    s = settle(est, crop(170, 60))  # window moves down: the face moves up
    assert s.tilt == pytest.approx(math.atan(40 / 500), abs=0.015)


def test_mirrored_camera_sign_option_flips_pan():
    img = photo("skimage_astronaut.png")
    est = HeadPoseEstimator(AngleConfig(pan_sign=-1.0))
    settle(est, shifted(img, 0, 0), 3)
    s = settle(est, shifted(img, 30, 0))
    assert s.pan < -0.03


def two_people_frame(dx: float) -> np.ndarray:
    img = cv2.resize(photo("fr_two_people.jpg"), (640, 376), interpolation=cv2.INTER_AREA)
    M = np.float32([[1, 0, dx], [0, 1, 52]])
    return cv2.warpAffine(img, M, (W, H), borderMode=cv2.BORDER_CONSTANT, borderValue=(90, 90, 90))


def mask(frame: np.ndarray, box: Box, pad: int = 20) -> np.ndarray:
    out = frame.copy()
    out[max(0, int(box.y) - pad):int(box.y + box.h) + pad, max(0, int(box.x) - pad):int(box.x + box.w) + pad] = 90
    return out


def test_two_faces_the_tracked_person_stays_the_same():
    frame = two_people_frame(0)
    tracker = FaceTracker()
    largest = tracker.update(frame).box
    assert largest is not None
    # acquire the OTHER (smaller) person while the largest is hidden, then show both and move them
    tracker = FaceTracker()
    first = tracker.update(mask(frame, largest))
    assert first.tracked and first.box is not None and abs(first.box.cx - largest.cx) > 150
    start = first.box.cx
    for k in range(1, 21):
        obs = tracker.update(two_people_frame(5 * k))
        assert obs.tracked and obs.box is not None
        assert obs.box.cx == pytest.approx(start + 5 * k, abs=15)  # never jumps to the larger face
    assert tracker.acquisitions == 1


def test_hidden_face_is_reported_lost_and_not_swapped_for_the_other_person():
    est = HeadPoseEstimator()
    frame = two_people_frame(0)
    s = settle(est, frame, 4)
    box = s.box
    assert s.tracked and box is not None
    hidden = mask(frame, box)
    states = [est.update(hidden) for _ in range(10)]
    assert [st.tracked for st in states[:2]] == [True, True]  # a short loss is bridged
    assert not any(st.tracked for st in states[3:])  # then reported lost
    assert all((st.pan, st.tilt) == (s.pan, s.tilt) for st in states)  # repeats, never invents
    back = settle(est, frame, 3)
    assert back.tracked and back.box is not None and abs(back.box.cx - box.cx) < 10
    assert est.tracker.acquisitions == 1


def test_no_face_reports_loss_with_no_made_up_angles():
    blank = np.full((H, W, 3), 120, np.uint8)
    img = photo("skimage_astronaut.png")
    no_face = cv2.resize(np.ascontiguousarray(img[250:, :]), (W, H))  # the suit, not the face
    est = HeadPoseEstimator()
    for frame in (blank, no_face):
        for _ in range(3):
            s = est.update(frame)
            assert not s.tracked and s.pan == 0.0 and s.tilt == 0.0 and s.box is None
    # after tracking, a long loss forgets the person but keeps repeating the last angles, untracked
    settle(est, shifted(img, 0, 0), 3)
    last = settle(est, shifted(img, 30, 0))
    assert last.tracked
    for _ in range(TrackerConfig().lose_frames + 5):
        s = est.update(blank)
    assert not s.tracked and (s.pan, s.tilt) == (last.pan, last.tilt)
    assert est.tracker.box is None


def test_bad_frames_and_config_rejected():
    with pytest.raises(ValueError):
        FaceTracker().update(np.zeros((10, 10, 5), np.uint8))
    with pytest.raises(ValueError):
        TrackerConfig(smoothing=0.0)
    with pytest.raises(ValueError):
        AngleConfig(focal_px=-1.0)
    with pytest.raises(ValueError, match="cascade"):
        FaceTracker(TrackerConfig(cascade="no_such_cascade.xml"))


# --- which face is acquired: the nearest (largest) one, then locked -------------------------------------------

TWO_PEOPLE = {"left": (234, 28, 178), "right": (786, 63, 173)}  # fr_two_people.jpg faces: x, y, width (px)
ASTRONAUT_FACE = (176, 66, 96)  # the face in skimage's astronaut photo (512 x 512): x, y, width (px)
GRAY = 100


def face_patch(img: np.ndarray, box: tuple[int, int, int], width: float) -> tuple[np.ndarray, float, float]:
    """The face ``box`` of ``img`` with one box width of its surroundings, scaled so the face is ``width``
    px wide; returns (patch, face centre x, face centre y) in patch pixels."""
    x, y, w = box
    x0, y0 = max(0, x - w), max(0, y - w)
    crop = img[y0:y + 2 * w, x0:x + 2 * w]
    s = width / w
    patch = cv2.resize(crop, None, fx=s, fy=s, interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    return patch, (x - x0 + w / 2) * s, (y - y0 + w / 2) * s


def compose(*faces: tuple[np.ndarray, float, float, float, float]) -> np.ndarray:
    """A 640x480 frame with each (patch, cx, cy, at_x, at_y) pasted so its face centre is at (at_x, at_y)."""
    out = np.full((H, W, 3), GRAY, np.uint8)
    for patch, cx, cy, ax, ay in faces:
        fx, fy = int(round(ax - cx)), int(round(ay - cy))
        x0, y0 = max(0, fx), max(0, fy)
        x1, y1 = min(W, fx + patch.shape[1]), min(H, fy + patch.shape[0])
        out[y0:y1, x0:x1] = patch[y0 - fy:y1 - fy, x0 - fx:x1 - fx]
    return out


def astronaut() -> np.ndarray:
    """skimage's bundled astronaut photograph (real face pixels, no shared data needed), BGR."""
    data = pytest.importorskip("skimage.data", reason="scikit-image (dev dependency) gives the bundled "
                                                      "astronaut photograph")
    return np.ascontiguousarray(data.astronaut()[:, :, ::-1])


def assert_locked_on(obs, x: float, y: float, width: float) -> None:
    assert obs.tracked and obs.box is not None
    assert abs(obs.box.cx - x) < 0.3 * width and abs(obs.box.cy - y) < 0.3 * width, (obs.box, x, y)
    assert 0.65 * width < obs.box.w < 1.5 * width, (obs.box, width)


def operator_and_background(near, far, near_w: float = 71, far_w: float = 50):
    """Frames of an operator (face ``near_w`` px, turning: moving right 2 px per frame) at (420, 250) and a
    person further back (``far_w`` px, still) at (150, 200): the sizes the issue's user measured."""
    a, b = face_patch(*near, near_w), face_patch(*far, far_w)
    return [(compose((*a, 420 + 2 * k, 250), (*b, 150, 200)), 420 + 2 * k) for k in range(20)]


def check_operator_wins_and_stays(frames, near_w: float = 71) -> None:
    tracker = FaceTracker()
    for frame, x in frames:
        assert_locked_on(tracker.update(frame), x, 250, near_w)  # never the face further back
    assert tracker.acquisitions == 1


# ("left", 71, 54) is the report: one coarse pass at 320 px found only the face further back
@pytest.mark.parametrize("operator,near_w,far_w", [("left", 71, 50), ("right", 71, 50), ("left", 71, 54)])
def test_two_people_photo_the_nearer_larger_face_is_acquired_and_kept(operator, near_w, far_w):
    img = photo("fr_two_people.jpg")
    other = "right" if operator == "left" else "left"
    frames = operator_and_background((img, TWO_PEOPLE[operator]), (img, TWO_PEOPLE[other]), near_w, far_w)
    check_operator_wins_and_stays(frames, near_w)


@pytest.mark.parametrize("near_w,far_w", [(71, 50), (62, 46), (90, 60), (120, 71)])
def test_astronaut_at_two_sizes_the_larger_wins_and_the_lock_holds(near_w, far_w):
    img = astronaut()
    frames = operator_and_background((img, ASTRONAUT_FACE), (img, ASTRONAUT_FACE), near_w, far_w)
    check_operator_wins_and_stays(frames, near_w)


def test_a_locked_smaller_face_is_kept_when_a_larger_one_appears():
    img = astronaut()
    small, large = face_patch(img, ASTRONAUT_FACE, 56), face_patch(img, ASTRONAUT_FACE, 90)
    tracker = FaceTracker()
    assert_locked_on(tracker.update(compose((*small, 160, 200))), 160, 200, 56)  # alone in view: acquired
    for k in range(15):  # the larger face enters and stays; the locked one moves a little
        assert_locked_on(tracker.update(compose((*small, 160 + k, 200), (*large, 440, 260))), 160 + k, 200, 56)
    assert tracker.acquisitions == 1


def test_detections_of_one_face_at_both_scales_are_merged():
    a, b, c = Box(100, 100, 50, 50), Box(104, 98, 56, 56), Box(300, 100, 40, 40)
    assert merge_boxes([c, a, b]) == [b, c]  # b and a are one face (the larger kept); largest first
    nested = [Box(100, 100, 50, 50), Box(110, 110, 20, 20)]  # sizes too different: two faces
    assert merge_boxes(nested) == nested
    cfg = TrackerConfig()
    gray = cv2.cvtColor(compose((*face_patch(astronaut(), ASTRONAUT_FACE, 98), 320, 240)), cv2.COLOR_BGR2GRAY)
    faces = detect_faces(load_cascade(cfg.cascade), gray, cfg)  # 49 px at the 320 px detection size: both bands
    assert len(faces) == 1 and abs(faces[0].cx - 320) < 20


def test_still_image_head_source_is_tracked_at_every_tick(tmp_path):
    from kagami.perception.headsource import make_head_source
    from kagami.perception.sources import SourceSpec

    path = tmp_path / "me.png"
    cv2.imwrite(str(path), compose((*face_patch(astronaut(), ASTRONAUT_FACE, 90), 300, 220)))
    head = make_head_source(SourceSpec("video", str(path)), loop=False)
    try:
        samples = [head.sample(t) for t in (0.0, 0.05, 3.0, 60.0)]
    finally:
        head.close()
    assert all(s is not None and s.tracked and abs(s.pan) < 0.01 and abs(s.tilt) < 0.01 for s in samples)


def test_headpose_cli_takes_a_still_image_and_rejects_an_unreadable_one(tmp_path, capsys):
    from kagami.perception.cli import headpose_main

    path = tmp_path / "me.jpg"
    cv2.imwrite(str(path), compose((*face_patch(astronaut(), ASTRONAUT_FACE, 90), 300, 220)))
    assert headpose_main([str(path)]) == 0
    out = capsys.readouterr()
    lines = out.out.strip().splitlines()
    assert lines[0] == "time,pan,tilt,tracked" and lines[1] == "0.000000,0.000000,0.000000,1"
    assert len(lines) == 3 and lines[2].startswith("BENCH headpose frames=1 tracked=1 fps=")
    assert "face acquired at t=0.000 s" in out.err and "w=" in out.err
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"not really" * 50)
    assert headpose_main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert "cannot read image" in err and "broken.png" in err and "Traceback" not in err
