"""State -> scene on the real Talos profile: link poses, meshes, skeleton, nudge targets and the
nearest-pair highlight, without a browser."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import trimesh

from kagami.console.collision import highlight, link_of
from kagami.console.meshes import part_mesh
from kagami.console.robot import ConsoleRobot, load_robot
from kagami.console.skeleton import confident, descriptor_targets, fit, nudge_targets, skeleton
from kagami.console.state import ConsoleState
from kagami.console.views import SceneTracker
from kagami.protocol import (BodyKeypoints, DescriptorTarget, Header, JointReference, JointState, NudgeOffset,
                             RetargetStatus, TaskFrame)

KP_NAMES = ["head", "neck", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist",
            "right_wrist", "waist"]
KP_POINTS = [[0, 0, 1.70], [0, 0, 1.50], [0, 0.19, 1.45], [0, -0.19, 1.45], [0.05, 0.25, 1.18],
             [0.25, -0.22, 1.30], [0.30, 0.28, 0.95], [0.45, -0.20, 1.45], [0, 0, 1.0]]


def hdr(source: str = "t", seq: int = 0) -> Header:
    return Header(source=source, seq=seq, stamp_ns=1, wall_ns=1)


def keypoints(seq: int = 0, conf: float = 1.0) -> BodyKeypoints:
    return BodyKeypoints(header=hdr("perception", seq), names=KP_NAMES, points=KP_POINTS, confidence=[conf] * 9)


@pytest.fixture(scope="module")
def talos() -> ConsoleRobot:
    return load_robot("talos")


def test_every_visual_part_loads_with_outward_normals(talos: ConsoleRobot) -> None:
    assert len(talos.parts) == len(talos.poser.names) and not talos.mesh_errors
    for obj in talos.poser.visual.geometryObjects:
        if "leg_right_1" in obj.name:  # mirrored in the URDF (scale y = -1)
            assert np.prod(np.sign(obj.meshScale)) < 0
            part = part_mesh(obj)
            mesh = trimesh.Trimesh(part.vertices, part.faces, process=False)
            assert mesh.volume > 0  # winding flipped back: outward normals
            break
    else:
        pytest.fail("no mirrored part found")


def test_placements_follow_joint_names_not_message_order(talos: ConsoleRobot) -> None:
    p = talos.poser
    names = ["arm_left_4_joint", "arm_left_1_joint", "head_1_joint"]
    q1, unk = p.configuration(names, [-1.2, 0.3, 0.4])
    q2, _ = p.configuration(names[::-1], [0.4, 0.3, -1.2])
    np.testing.assert_array_equal(q1, q2)
    assert unk == ()
    _, unk = p.configuration(["arm_left_4_joint", "no_such_joint"], [0.0, 1.0])
    assert unk == ("no_such_joint",)
    # unnamed joints keep the profile's reference posture
    q3, _ = p.configuration([], [])
    np.testing.assert_array_equal(q3, talos.q_reference)


def test_elbow_rotation_moves_the_forearm_rigidly_about_the_elbow_axis(talos: ConsoleRobot) -> None:
    """Geometry placements: the wrist part turns about the elbow joint axis by exactly Δθ."""
    p = talos.poser
    jid = p.model.getJointId("arm_left_4_joint")
    wrist = p.names.index("arm_left_7_link_0")
    angles = (-0.4, -1.4)
    poses, elbows, axes = [], [], []
    for a in angles:
        q, _ = p.configuration(["arm_left_4_joint"], [a])
        poses.append(p.placements(q)[wrist])
        elbows.append(p.data.oMi[jid].translation.copy())
        axes.append(p.data.oMi[jid].rotation @ np.asarray(p.data.joints[jid].S).reshape(6, -1)[3:, 0])
    np.testing.assert_allclose(elbows[0], elbows[1], atol=1e-12)  # the elbow itself does not move
    r0, r1 = (pin.Quaternion(x[0], x[1], x[2], x[3]).matrix() for x in poses)
    rel = pin.AngleAxis(r1 @ r0.T)
    assert rel.angle == pytest.approx(abs(angles[1] - angles[0]), abs=1e-9)
    assert abs(float(rel.axis @ axes[0])) == pytest.approx(1.0, abs=1e-9)  # about the joint axis
    c = elbows[0]
    assert np.linalg.norm(poses[0][4:] - c) == pytest.approx(np.linalg.norm(poses[1][4:] - c), abs=1e-9)


def test_skeleton_fit_maps_anchor_midpoint_and_scales_lengths(talos: ConsoleRobot) -> None:
    pts = confident(keypoints())
    f = fit(pts, talos.maps)
    assert f is not None
    robot_mid = np.mean([m.robot_anchor for m in talos.maps.values()], axis=0)
    human_mid = (pts["left_shoulder"] + pts["right_shoulder"]) / 2
    np.testing.assert_allclose(f.apply(human_mid)[0], robot_mid, atol=1e-12)
    a, b = f.apply(pts["left_elbow"])[0], f.apply(pts["left_wrist"])[0]
    assert np.linalg.norm(b - a) == pytest.approx(f.scale * np.linalg.norm(pts["left_wrist"] - pts["left_elbow"]))
    view = skeleton(pts, f)
    assert view.segments.shape == (8, 2, 3)  # every bone between the 9 keypoints
    # low confidence keypoints are not drawn
    assert confident(keypoints(conf=0.1)) == {}
    assert fit({}, talos.maps) is None


def test_nudge_target_is_reference_plus_offset(talos: ConsoleRobot) -> None:
    """Sec. V: p_d = p_r + Δp, p_r being retarget's own descriptor target."""
    kp = keypoints()
    pts = confident(kp)
    refs = descriptor_targets(pts, talos.maps)
    assert set(refs) == set(talos.maps)
    m = talos.maps["right_wrist"]
    expected_pr = m.robot_anchor + m.scale * (m.axes @ (pts["right_wrist"] - pts["right_shoulder"]))
    np.testing.assert_allclose(refs["right_wrist"], expected_pr)
    frame = TaskFrame(header=hdr("sync"), target_ns=1, body_valid=True, head_valid=False,
                      descriptors=[DescriptorTarget(name="right_wrist", position=[0.5, -0.2, 1.4], velocity=[0, 0, 0])],
                      nudges=[NudgeOffset(descriptor="right_wrist", offset=[0.05, 0.0, -0.02]),
                              NudgeOffset(descriptor="left_wrist", offset=[0.0, 0.0, 0.0]),
                              NudgeOffset(descriptor="nose", offset=[0.0, 0.01, 0.0])],
                      selected="right_wrist")
    targets = {t.descriptor: t for t in nudge_targets(frame, talos.maps, kp)}
    assert set(targets) == {"right_wrist", "nose"}  # zero nudges are not drawn
    pr = m.robot_anchor + m.scale * (m.axes @ (np.array([0.5, -0.2, 1.4]) - pts["right_shoulder"]))
    np.testing.assert_allclose(targets["right_wrist"].target, pr + [0.05, 0.0, -0.02])
    assert targets["nose"].base is None and targets["nose"].target is None
    assert "+5.0" in targets["right_wrist"].describe()


def test_nearest_pair_highlight_by_link_or_geometry_name(talos: ConsoleRobot) -> None:
    p = talos.poser
    st = RetargetStatus(header=hdr("retarget"), nearest_pair=["arm_left_7_link", "leg_left_1_link_0"],
                        nearest_distance=0.03)
    h = highlight(st, p.names, p.links, warn_distance=0.05)
    assert h is not None and {p.links[i] for i in h.parts} == {"arm_left_7_link", "leg_left_1_link"}
    assert h.links == ("arm_left_7_link", "leg_left_1_link")
    far = RetargetStatus(header=hdr("retarget"), nearest_pair=["arm_left_7_link", "leg_left_1_link"],
                         nearest_distance=0.2)
    assert highlight(far, p.names, p.links, 0.05) is None
    assert highlight(RetargetStatus(header=hdr("retarget")), p.names, p.links) is None
    assert link_of("arm_left_4_link_12") == "arm_left_4_link"


def test_scene_tracker_sends_only_what_changed_and_hides_a_stale_human(talos: ConsoleRobot) -> None:
    s = ConsoleState()
    tr = SceneTracker(talos)
    assert tr.step(s.snapshot(0.0)).robot is None
    s.on_state(JointState(header=hdr("sim", 1), names=["arm_left_4_joint", "bogus"], q=[-1.0, 0.0], qd=[0, 0],
                          tau=[0, 0]), now=1.0)
    s.on_reference(JointReference(header=hdr("retarget", 1), names=["arm_left_4_joint"], q=[-0.5], qd=[0], qdd=[0]),
                   now=1.0)
    s.on_keypoints(keypoints(1), now=1.0)
    up = tr.step(s.snapshot(1.01))
    assert up.robot is not None and up.ghost is not None and up.unknown_joints == ("bogus",)
    assert not np.allclose(up.robot, up.ghost)
    assert up.skeleton is not None and len(up.skeleton.segments) == 8 and set(up.targets) == set(talos.maps)
    again = tr.step(s.snapshot(1.02))
    assert again.robot is None and again.ghost is None and again.skeleton is None
    gone = tr.step(s.snapshot(3.0))  # keypoints 2 s old
    assert gone.skeleton is not None and len(gone.skeleton.segments) == 0 and gone.targets == {}
    assert tr.step(s.snapshot(3.1)).skeleton is None
    s.on_retarget(RetargetStatus(header=hdr("retarget", 2), nearest_pair=["arm_left_7_link", "torso_2_link"],
                                 nearest_distance=0.01), now=3.2)
    up = tr.step(s.snapshot(3.2))
    assert up.pair is not None and up.pair.highlight is not None
    assert set(up.link_positions) >= {"arm_left_7_link", "torso_2_link"}
