"""Source specs, clip requests from the network, and body playback (start/stop/finish)."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.perception import bvh
from kagami.perception.sensor import SensorParams
from kagami.perception.sources import (BodyPlayer, BvhBody, SourceSpec, list_clips, parse_source, resolve_clip,
                                       synthetic_body)


@pytest.mark.parametrize("text,role,spec", [
    ("synthetic", "body", SourceSpec("synthetic")), ("bvh:clips/a.bvh", "body", SourceSpec("bvh", "clips/a.bvh")),
    ("none", "head", SourceSpec("none")), ("video:/x/y.mp4", "head", SourceSpec("video", "/x/y.mp4")),
    ("camera:0", "head", SourceSpec("camera", "0")), (" Synthetic ", "head", SourceSpec("synthetic"))])
def test_parse_source(text, role, spec):
    assert parse_source(text, role) == spec


@pytest.mark.parametrize("text,role,needle", [
    ("bvh", "body", "needs an argument"), ("video:a.mp4", "body", "unknown body source"),
    ("bvh:a.bvh", "head", "unknown head source"), ("camera:front", "head", "integer"),
    ("synthetic:3", "body", "takes no argument"), ("kinect", "body", "use synthetic")])
def test_parse_source_errors(text, role, needle):
    with pytest.raises(ValueError, match=needle):
        parse_source(text, role)


def test_resolve_clip_stays_inside_the_clip_directory(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "a.bvh").write_text("x")
    (tmp_path.parent / "outside.bvh").write_text("x")
    assert resolve_clip("sub/a.bvh", tmp_path) == ((tmp_path / "sub" / "a.bvh").resolve(), None)
    assert resolve_clip("sub/a.bvh@60", tmp_path)[1] == 60.0
    assert resolve_clip(f"{tmp_path / 'sub' / 'a.bvh'}@30", tmp_path) == ((tmp_path / "sub" / "a.bvh").resolve(), 30.0)
    assert list_clips(tmp_path) == ["sub/a.bvh"]
    for bad, needle in [("../outside.bvh", "inside"), (str(tmp_path.parent / "outside.bvh"), "inside"),
                        ("sub/../../outside.bvh", "inside"),
                        ("sub/a.txt", ".bvh"), ("sub/a.bvh@fast", "fps"), ("sub/a.bvh@-3", "positive")]:
        with pytest.raises(ValueError, match=needle):
            resolve_clip(bad, tmp_path)
    with pytest.raises(FileNotFoundError):
        resolve_clip("sub/b.bvh", tmp_path)
    with pytest.raises(ValueError, match="clip directory"):
        resolve_clip("sub/a.bvh", "")


def ramp_body(loop: bool) -> BvhBody:
    pts = np.zeros((11, 9, 3))
    pts[:, :, 0] = np.arange(11)[:, None]  # x = frame index, 10 fps
    return BvhBody(pts, 0.1, loop, "bvh:ramp")


def test_bvh_body_interpolates_plays_once_or_loops():
    once, looped = ramp_body(False), ramp_body(True)
    assert once.sample(0.25)[0, 0] == pytest.approx(2.5)
    assert once.sample(1.0)[0, 0] == pytest.approx(10.0)
    assert once.sample(1.05) is None
    assert looped.sample(1.25)[0, 0] == pytest.approx(2.5)


def test_player_start_stop_restart_and_finish():
    player = BodyPlayer(ramp_body(False))
    assert player.tick(100.0).points[0, 0] == pytest.approx(0.0)  # clock starts at the first tick
    assert player.tick(100.5).points[0, 0] == pytest.approx(5.0)
    player.stop()
    assert player.tick(100.6) is None and not player.running
    player.start()  # restarts the clip from the beginning
    assert player.tick(200.0).points[0, 0] == pytest.approx(0.0)
    assert player.tick(201.2) is None and player.finished and not player.running
    player.start(synthetic_body("wave"))
    r = player.tick(300.0)
    assert r is not None and r.points.shape == (9, 3) and player.source_name == "synthetic:wave"
    assert player.switches == 1


def test_player_without_source_or_not_autostarted_publishes_nothing():
    assert BodyPlayer(None).tick(1.0) is None
    p = BodyPlayer(synthetic_body(), running=False)
    assert p.tick(1.0) is None
    p.start()
    assert p.tick(2.0) is not None


def test_player_applies_latency_and_dropout():
    p = BodyPlayer(ramp_body(False), SensorParams(latency_s=0.3))
    p.tick(10.0)
    assert p.tick(10.8).points[0, 0] == pytest.approx(5.0)  # shows the person 0.3 s earlier
    d = BodyPlayer(synthetic_body(), SensorParams(dropout=1.0))
    assert d.tick(1.0) is None and d.running and d.sensor.frames_dropped == 1


def test_synthetic_body_descriptor_order():
    pts = synthetic_body().sample(0.0)
    assert pts.shape == (len(bvh.DESCRIPTORS), 3)
    with pytest.raises(ValueError):
        synthetic_body("moonwalk")


def test_positional_source_words_become_flags():
    from kagami.perception.service import expand_positional

    assert expand_positional(["--robot", "r", "bvh", "a.bvh", "video", "v.mp4", "--fps", "60"]) == [
        "--robot", "r", "--fps", "60", "--body", "bvh:a.bvh", "--head", "video:v.mp4"]
    assert expand_positional(["camera", "0", "--help"]) == ["--help", "--head", "camera:0"]
    assert expand_positional(["synthetic"]) == ["--body", "synthetic", "--head", "synthetic"]
    with pytest.raises(ValueError, match="unknown source word"):
        expand_positional(["kinect"])
