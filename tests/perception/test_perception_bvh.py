"""BVH reader, forward kinematics, descriptor mapping, human frame and resampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kagami.perception import bvh
from support.harness import shared_data

# ---------------------------------------------------------------- independent reference maths


def rot(axis: str, deg: float) -> np.ndarray:
    """Rodrigues' formula for a rotation about a coordinate axis (independent of bvh.py)."""
    k = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}[axis]
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    a = math.radians(deg)
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


def chain_clip(frames: list[list[float]], offsets: list[tuple[float, float, float]], order: str = "ZYX") -> bvh.Clip:
    """A root (6 channels) plus a chain of 3-channel joints, written to text and parsed back."""
    rch = tuple(f"{a}rotation" for a in order)
    joints = [bvh.Joint("Root", -1, (0.0, 0.0, 0.0), ("Xposition", "Yposition", "Zposition") + rch)]
    for i, off in enumerate(offsets):
        joints.append(bvh.Joint(f"J{i}", i, off, rch))
    joints.append(bvh.Joint(f"J{len(offsets) - 1}_End", len(offsets), (0.0, 0.0, 0.0), (), end_site=True))
    clip = bvh.Clip(tuple(joints), np.array(frames, float), 1 / 30, 0.01, "unknown")
    return bvh.parse_bvh(bvh.format_bvh(clip))


def test_round_trip_planar_chain_gives_known_positions():
    # Three links of lengths 1, 2, 3 along x, rotated only about z: closed-form planar FK.
    offsets = [(1.0, 0.0, 0.0), (2.0, 0.0, 0.0), (3.0, 0.0, 0.0)]
    rng = np.random.default_rng(1)
    frames, expected = [], []
    for _ in range(5):
        base = rng.uniform(-2, 2, 3)
        angles = rng.uniform(-170, 170, 4)  # root, J0, J1, J2
        row = list(base) + [angles[0], 0.0, 0.0]
        for a in angles[1:]:
            row += [a, 0.0, 0.0]
        frames.append(row)
        pts, phi, p = [base.copy()], 0.0, base.copy()
        for k, (L, _, _) in enumerate(offsets):
            phi += math.radians(angles[k])
            p = p + L * np.array([math.cos(phi), math.sin(phi), 0.0])
            pts.append(p.copy())
        expected.append(pts)
    clip = chain_clip(frames, offsets)
    got = clip.positions()
    assert got.shape == (5, 5, 3)
    np.testing.assert_allclose(got[:, :4], np.array(expected), atol=1e-4)
    np.testing.assert_allclose(got[:, 4], got[:, 3], atol=1e-9)  # zero-offset end site


@pytest.mark.parametrize("order", ["ZYX", "ZXY", "XYZ"])
def test_round_trip_3d_rotations_compose_in_channel_order(order):
    offsets = [(0.0, 10.0, 0.0), (4.0, 0.0, 1.0)]
    a = {"Z": 30.0, "Y": -50.0, "X": 70.0}
    b = {"Z": -20.0, "Y": 15.0, "X": 100.0}
    row = [1.0, 2.0, 3.0] + [a[c] for c in order] + [b[c] for c in order] + [0.0, 0.0, 0.0]
    clip = chain_clip([row], offsets, order)
    Ra = rot(order[0], a[order[0]]) @ rot(order[1], a[order[1]]) @ rot(order[2], a[order[2]])
    Rb = rot(order[0], b[order[0]]) @ rot(order[1], b[order[1]]) @ rot(order[2], b[order[2]])
    p0 = np.array([1.0, 2.0, 3.0])
    p1 = p0 + Ra @ np.array(offsets[0])
    p2 = p1 + Ra @ Rb @ np.array(offsets[1])
    np.testing.assert_allclose(clip.positions()[0, :3], [p0, p1, p2], atol=1e-4)


def test_human_frame_axes_units_and_origin_on_known_skeleton(bandai_tpose):
    clip = bandai_tpose()
    assert clip.kind == "bandai" and clip.scale == pytest.approx(0.01)
    pts = bvh.human_points(clip)
    # file (X, Y, Z) cm -> human (x fwd = Z, y left = X, z up = Y) m; origin between ankles on the floor.
    np.testing.assert_allclose(pts["waist"][0], [0.0, 0.0, 0.95], atol=1e-6)
    np.testing.assert_allclose(pts["left_shoulder"][0], [0.0, 0.17, 1.40], atol=1e-6)
    np.testing.assert_allclose(pts["right_wrist"][0], [0.0, -0.70, 1.40], atol=1e-6)
    np.testing.assert_allclose(pts["head"][0], [0.0, 0.0, 1.55], atol=1e-6)
    np.testing.assert_allclose(pts["left_toe"][0], [0.14, 0.09, 0.0], atol=1e-6)  # toes point forward (+x)


@pytest.mark.parametrize("yaw,shift", [(90.0, (0.0, 0.0)), (-135.0, (250.0, -40.0)), (30.0, (-10.0, 500.0))])
def test_human_frame_removes_heading_and_position(bandai_tpose, yaw, shift):
    ref = bvh.descriptor_track(bandai_tpose(), 14.0).points
    got = bvh.descriptor_track(bandai_tpose(yaw, shift), 14.0).points
    np.testing.assert_allclose(got, ref, atol=1e-6)


def test_resampling_rate_count_and_interpolation():
    # Root moving linearly in x at 1 unit per frame, 30 fps: resampled positions are exact.
    frames = [[float(k), 0, 0, 0, 0, 0, 0, 0, 0] for k in range(31)]
    clip = chain_clip(frames, [(1.0, 0.0, 0.0)])
    assert clip.duration == pytest.approx(1.0)
    t = bvh.sample_times(clip.duration, 14.0)
    assert len(t) == 15 and t[-1] == pytest.approx(1.0)
    x = bvh.interpolate(clip.positions()[:, 0, 0], clip.frame_time, t)
    np.testing.assert_allclose(x, t * 30.0, atol=1e-6)
    looped = bvh.sample_times(clip.duration, 14.0, loop=True, n=40)
    assert len(looped) == 40 and looped.max() <= clip.duration


def test_fps_override_changes_duration_not_poses(bandai_tpose):
    clip = bandai_tpose()
    fast = bvh.parse_bvh(bvh.format_bvh(clip), fps=120.0)
    assert fast.frame_time == pytest.approx(1 / 120) and fast.duration == pytest.approx(1 / 120)
    with pytest.raises(bvh.BVHError):
        bvh.parse_bvh(bvh.format_bvh(clip), fps=0.0)


@pytest.mark.parametrize("text,needle", [
    ("", "MOTION"),
    ("HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1\n", "frames"),
    ("HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2\n", "values"),
    ("HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\nnan\n", "NaN"),
    ("HIERARCHY\nROOT A\n{\nOFFSET 0 x 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1\n", "OFFSET"),
    ("HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 1 Wrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1\n", "CHANNELS"),
    ("HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\nMOTION\nFrames: 1\nFrame Time: 0.1\n1\n", "unterminated"),
    ("HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: -1\n1\n", "positive"),
])
def test_malformed_bvh_gives_clear_error(text, needle):
    with pytest.raises(bvh.BVHError, match=needle):
        bvh.parse_bvh(text)


def test_missing_file_and_unknown_skeleton():
    with pytest.raises(FileNotFoundError):
        bvh.load_bvh("no/such/clip.bvh")
    clip = chain_clip([[0.0] * 9], [(1.0, 0.0, 0.0)])
    with pytest.raises(bvh.BVHError, match="unknown skeleton"):
        bvh.descriptor_track(clip)


# ---------------------------------------------------------------- real motion capture


CLIPS = {
    "cmu_wave": ("mocap", "cmu", "141_16_wave_hello.bvh"),
    "bn_wave": ("mocap", "bandai_namco", "dataset-2_wave-right-hand_normal_001.bvh"),
    "bn_raise": ("mocap", "bandai_namco", "dataset-2_raise-up-right-hand_normal_001.bvh"),
    "bn_walk": ("mocap", "bandai_namco", "dataset-1_walk_normal_001.bvh"),
}


def load(name: str, **kw) -> bvh.Clip:
    return bvh.load_bvh(shared_data(*CLIPS[name]), **kw)


@pytest.mark.parametrize("name,kind,joints,frames", [
    ("cmu_wave", "cmu", 31, 299), ("bn_wave", "bandai", 22, 187), ("bn_raise", "bandai", 22, 59),
    ("bn_walk", "bandai", 22, 195)])
def test_both_conventions_load(name, kind, joints, frames):
    clip = load(name)
    assert clip.kind == kind
    assert sum(not j.end_site for j in clip.joints) == joints
    assert clip.n_frames == frames
    assert np.isfinite(clip.positions()).all()


@pytest.mark.parametrize("name", list(CLIPS))
def test_segment_lengths_are_plausible_metres_and_rigid(name):
    pts = bvh.human_points(load(name))
    for a, b, lo, hi in [("left_shoulder", "left_elbow", 0.22, 0.36), ("right_shoulder", "right_elbow", 0.22, 0.36),
                         ("left_elbow", "left_wrist", 0.18, 0.32), ("right_elbow", "right_wrist", 0.18, 0.32),
                         ("left_shoulder", "right_shoulder", 0.15, 0.45), ("neck", "waist", 0.2, 0.6)]:
        d = np.linalg.norm(pts[a] - pts[b], axis=1)
        assert lo < d.mean() < hi, (a, b, d.mean())
        assert d.std() < 0.01, (a, b, d.std())  # rigid segments
    assert 1.2 < pts["head"][:, 2].mean() < 1.9  # standing adult, head well above the floor
    assert abs(pts["waist"][0, 1]) < 0.25 and pts["waist"][0, 2] > 0.8


@pytest.mark.parametrize("name", list(CLIPS))
def test_person_faces_plus_x_with_left_on_plus_y(name):
    pts = bvh.human_points(load(name))
    assert pts["left_shoulder"][0, 1] > pts["right_shoulder"][0, 1]
    assert pts["left_hip"][0, 1] > pts["right_hip"][0, 1]
    # toes point forward of the ankles (a mirrored or rotated frame would fail this)
    fwd = np.concatenate([pts["left_toe"][:, 0] - pts["left_ankle"][:, 0],
                          pts["right_toe"][:, 0] - pts["right_ankle"][:, 0]])
    assert np.median(fwd) > 0.03


@pytest.mark.parametrize("name", ["bn_raise", "bn_wave", "cmu_wave"])
def test_right_hand_rises_above_shoulder(name):
    track = bvh.descriptor_track(load(name, fps=60 if name.startswith("cmu") else None), 14.0)
    n = track.names
    rw, rs = track.points[:, n.index("right_wrist"), 2], track.points[:, n.index("right_shoulder"), 2]
    lw, ls = track.points[:, n.index("left_wrist"), 2], track.points[:, n.index("left_shoulder"), 2]
    assert rw[0] < rs[0]  # starts with the hand down
    assert (rw - rs).max() > 0.1  # right hand raised well above the shoulder
    assert (lw < ls).all()  # left hand stays down


@pytest.mark.parametrize("name,fps,min_swings", [("bn_wave", None, 5), ("cmu_wave", 60, 2)])
def test_wave_clip_oscillates_laterally(name, fps, min_swings):
    track = bvh.descriptor_track(load(name, fps=fps), 30.0)
    n = track.names
    rw = track.points[:, n.index("right_wrist")]
    raised = rw[:, 2] > track.points[:, n.index("right_shoulder"), 2]
    y = rw[raised, 1] - rw[raised, 1].mean()
    # count direction changes of the lateral hand motion (hysteresis 2 cm)
    swings, ref, direction = 0, y[0], 0
    for v in y[1:]:
        if direction >= 0 and v < ref - 0.02:
            swings += direction == 1
            direction, ref = -1, v
        elif direction <= 0 and v > ref + 0.02:
            swings += direction == -1
            direction, ref = 1, v
        elif (direction == 1 and v > ref) or (direction == -1 and v < ref):
            ref = v
    assert swings >= min_swings, swings


def test_walk_travels_forward_and_follow_anchor_keeps_it_near_origin():
    first = bvh.human_points(load("bn_walk"))
    assert first["waist"][-1, 0] - first["waist"][0, 0] > 5.0  # ~8 m along +x, walking forward
    assert abs(first["waist"][-1, 1]) < 1.0
    follow = bvh.human_points(load("bn_walk"), anchor="follow")
    assert np.abs(follow["waist"][:, :2]).max() < 0.6


def test_keypoint_frames_dicts_at_rate():
    frames = bvh.keypoint_frames(load("bn_raise"), rate=14.0)
    assert len(frames) == 28  # 58 frames / 30 fps = 1.93 s -> t = 0 .. 27/14
    assert set(frames[0]) == set(bvh.DESCRIPTORS)
    assert all(len(p) == 3 and all(math.isfinite(c) for c in p) for p in frames[5].values())
