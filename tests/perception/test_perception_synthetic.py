"""The procedural demonstrator: proportions, gestures by their defining property, smoothness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kagami.perception.bvh import DESCRIPTORS
from kagami.perception.synthetic import GESTURES, Body, Demonstrator, head_angles, smoothstep

TIMES = np.arange(0.0, 24.0, 1 / 14)


def track(demo: Demonstrator, times=TIMES) -> dict[str, np.ndarray]:
    pts = [demo.points(float(t)) for t in times]
    return {n: np.array([p[n] for p in pts]) for n in DESCRIPTORS}


def test_segment_lengths_are_exact_in_every_gesture_and_blend():
    body = Body()
    pts = track(Demonstrator())
    for side in ("left", "right"):
        np.testing.assert_allclose(np.linalg.norm(pts[f"{side}_elbow"] - pts[f"{side}_shoulder"], axis=1),
                                   body.upper_arm, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(pts[f"{side}_wrist"] - pts[f"{side}_elbow"], axis=1),
                                   body.forearm, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(pts["left_shoulder"] - pts["right_shoulder"], axis=1),
                               2 * body.shoulder_half_width, atol=1e-9)


def test_realistic_proportions_in_human_frame():
    p = Demonstrator(gestures=("idle",)).points(0.0)
    assert 1.5 < p["head"][2] < 1.8 and 0.9 < p["waist"][2] < 1.1
    assert p["left_shoulder"][1] > 0 > p["right_shoulder"][1]  # y is the person's left
    assert p["left_wrist"][2] < p["left_elbow"][2] < p["left_shoulder"][2]  # arms hang at rest


def test_every_gesture_has_its_defining_property():
    def one(g: str, times=np.arange(0.0, 4.0, 1 / 14)) -> dict[str, np.ndarray]:
        return track(Demonstrator(gestures=(g,)), times)

    wave = one("wave")
    assert (wave["right_wrist"][:, 2] > wave["right_shoulder"][:, 2] + 0.1).all()
    assert np.ptp(wave["right_wrist"][:, 1]) > 0.15  # swings side to side
    assert (wave["left_wrist"][:, 2] < wave["left_shoulder"][:, 2]).all()
    reach = one("reach_forward")
    assert (reach["left_wrist"][:, 0] > 0.45).all() and (reach["right_wrist"][:, 0] > 0.45).all()
    up = one("raise_both")
    assert (up["left_wrist"][:, 2] > up["head"][:, 2]).all() and (up["right_wrist"][:, 2] > up["head"][:, 2]).all()
    point = one("point")
    d = point["right_wrist"] - point["right_shoulder"]
    assert (d[:, 0] > 0.4).all() and (d[:, 1] < -0.1).all()  # forward and to the right
    clap = one("clap")
    gap = np.linalg.norm(clap["left_wrist"] - clap["right_wrist"], axis=1)
    assert gap.min() < 0.08 and gap.max() > 0.25  # the hands meet and part
    idle = one("idle")
    assert np.ptp(idle["neck"][:, 1]) > 0.02  # sways


def test_cycle_visits_every_gesture_and_blends_smoothly():
    demo = Demonstrator()
    assert [demo.gesture_at(k * demo.hold_s + 0.1) for k in range(len(GESTURES))] == list(GESTURES)
    pts = track(demo, np.arange(0.0, 2 * len(GESTURES) * demo.hold_s, 1 / 14))
    # A 14 Hz stream of a human never jumps: wrists move < 0.25 m per frame (3.5 m/s) everywhere.
    for n in ("left_wrist", "right_wrist"):
        assert np.linalg.norm(np.diff(pts[n], axis=0), axis=1).max() < 0.25


def test_smoothstep_is_c1_and_clamped():
    assert smoothstep(-1) == 0 and smoothstep(0) == 0 and smoothstep(1) == 1 and smoothstep(2) == 1
    assert smoothstep(0.5) == pytest.approx(0.5)
    h = 1e-6
    for x in (1e-9, 1 - 1e-9):  # zero slope at both ends
        assert abs(smoothstep(x + h) - smoothstep(x - h)) / (2 * h) < 1e-3


def test_head_angles_bounded_and_moving():
    pans, tilts = zip(*(head_angles(t) for t in TIMES))
    assert max(map(abs, pans)) <= 0.35 + 1e-12 and max(map(abs, tilts)) <= 0.15 + 1e-12
    assert np.ptp(pans) > 0.5 and np.ptp(tilts) > 0.2
    assert all(math.isfinite(v) for v in pans + tilts)


def test_unknown_gesture_is_rejected():
    with pytest.raises(ValueError, match="unknown gesture"):
        Demonstrator(gestures=("moonwalk",))
