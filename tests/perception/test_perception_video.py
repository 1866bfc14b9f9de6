"""Frame sources: video files on their own clock, and the camera reader thread."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from kagami.perception.video import Camera, StillImage, VideoFile, is_still_image, open_frames  # noqa: E402


@pytest.fixture
def numbered_video(tmp_path):
    """20 frames at 10 fps; frame k is uniformly gray level 10 * k."""
    path = tmp_path / "n.avi"
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for k in range(20):
        out.write(np.full((48, 64, 3), 10 * k, np.uint8))
    out.release()
    return path


def level(frame) -> int:
    return int(round(float(frame.mean()) / 10.0))


def test_frame_at_follows_the_video_clock_and_ends(numbered_video):
    v = VideoFile(str(numbered_video))
    assert v.fps == pytest.approx(10.0) and v.frame_count == 20
    assert [level(v.frame_at(t)) for t in (0.0, 0.05, 0.31, 1.0, 1.95)] == [0, 0, 3, 10, 19]
    assert level(v.frame_at(0.2)) == 2  # time going back restarts the file
    assert v.frame_at(2.05) is None and v.ended
    v.close()


def test_looping_video_wraps(numbered_video):
    v = VideoFile(str(numbered_video), loop=True)
    assert level(v.frame_at(2.3)) == 3 and level(v.frame_at(4.55)) == 5 and not v.ended
    assert [t for t, _ in v.frames()][:3] == pytest.approx([0.0, 0.1, 0.2])
    v.close()


def test_missing_or_unreadable_video(tmp_path):
    with pytest.raises(FileNotFoundError):
        VideoFile(str(tmp_path / "none.mp4"))
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video" * 100)
    with pytest.raises(ValueError, match="cannot read video"):
        VideoFile(str(bad))
    with pytest.raises(ValueError, match="not a file"):
        VideoFile(str(tmp_path))


def test_camera_reader_thread_gives_the_newest_frame(numbered_video):
    cam = Camera(str(numbered_video))  # any capture OpenCV opens; a real webcam is index 0
    try:
        assert cam.latest() is not None and cam.latest().shape == (48, 64, 3)
        assert cam.frames_read >= 1
    finally:
        cam.close()


def test_camera_that_cannot_open_is_a_clear_error():
    with pytest.raises(ValueError, match="cannot open camera"):
        Camera(97)


def test_still_image_is_a_one_frame_source_that_never_ends(tmp_path):
    img = np.full((48, 64, 3), 70, np.uint8)
    png = tmp_path / "still.png"
    cv2.imwrite(str(png), img)
    disguised = tmp_path / "still.avi"  # an image by its content, whatever its name
    disguised.write_bytes(png.read_bytes())
    for path in (png, disguised):
        assert is_still_image(path)
        src = open_frames(path, loop=False)
        assert isinstance(src, StillImage) and src.frame_count == 1
        assert all(level(src.frame_at(t)) == 7 for t in (0.0, 0.5, 100.0)) and not src.ended
        assert [(t, level(f)) for t, f in src.frames()] == [(0.0, 7)]
        src.close()


def test_video_files_still_open_as_videos_and_bad_images_are_clear_errors(numbered_video, tmp_path):
    assert not is_still_image(numbered_video) and isinstance(open_frames(numbered_video), VideoFile)
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"not an image" * 100)
    with pytest.raises(ValueError, match="cannot read image"):
        open_frames(bad)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        open_frames(tmp_path / "none.png")
