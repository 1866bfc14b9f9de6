"""Face tracker and Section VI head angles on real photographs (shifted and cropped frames)."""

from __future__ import annotations

import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from kagami.perception.face import Box, FaceTracker, TrackerConfig  # noqa: E402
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
