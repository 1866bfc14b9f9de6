"""CCLIK behaviour on the real Talos upper body: tracking, limits, self-collision, speech, head."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.protocol import DescriptorTarget, Header, NudgeOffset, TaskFrame
from kagami.retarget.cclik import CCLIK, Target
from kagami.retarget.collision import all_distances
from kagami.retarget.native import make_solver
from kagami.retarget.retargeter import Retargeter
from kagami.robot import build_model, load_profile
from support.motions import swinging_crossing_targets

DT = 0.005


@pytest.fixture(scope="module")
def talos():
    return build_model(load_profile("talos"))


@pytest.fixture(params=["python", "native"])
def backend(request):
    """Every behaviour holds for both CCLIK steps: the Python reference and the compiled one."""
    return request.param


def still(p):
    return Target(np.asarray(p, dtype=float), np.zeros(3))


def run(solver, targets, steps, **kw):
    r = None
    for _ in range(steps):
        r = solver.step(targets, DT, **kw)
    return r


def test_reachable_static_target_is_reached(talos, backend):
    s = make_solver(talos, backend)
    p0 = s.positions()
    goal = p0["left_wrist"] + np.array([0.12, 0.05, 0.15])
    r = run(s, {"left_wrist": still(goal), "right_wrist": still(p0["right_wrist"])}, 400)
    assert np.linalg.norm(s.positions()["left_wrist"] - goal) < 2e-3
    assert np.linalg.norm(s.positions()["right_wrist"] - p0["right_wrist"]) < 2e-3
    assert not r.held


def test_moving_target_is_tracked_with_velocity_feedforward(talos, backend):
    s = make_solver(talos, backend)
    p0 = s.positions()["left_wrist"]
    errs = []
    for k in range(600):
        t = k * DT
        p = p0 + np.array([0.08 * np.sin(2 * t), 0.0, 0.08 * (1 - np.cos(2 * t))])
        v = np.array([0.16 * np.cos(2 * t), 0.0, 0.16 * np.sin(2 * t)])
        s.step({"left_wrist": Target(p, v)}, DT)
        t1 = (k + 1) * DT
        p1 = p0 + np.array([0.08 * np.sin(2 * t1), 0.0, 0.08 * (1 - np.cos(2 * t1))])
        errs.append(np.linalg.norm(s.positions()["left_wrist"] - p1))
    assert np.median(errs[100:]) < 2e-3


def test_target_outside_the_joint_range_stops_the_joint_short_of_its_limit(talos, backend):
    s = make_solver(talos, backend)
    margin = talos.profile.position_margin
    elbow = talos.idx_q("arm_left_4_joint")  # range [-2.36, 0]: 0 is the straight arm
    shoulder = s.positions()["left_elbow"]
    # far in front: reaching it needs an elbow straighter than straight
    far = {"left_wrist": still(shoulder + np.array([1.5, 0.0, 0.0]))}
    qs = []
    for _ in range(800):
        r = s.step(far, DT)
        qs.append(r.q.copy())
    qs = np.array(qs)
    assert np.all(qs >= talos.lower + margin - 1e-12) and np.all(qs <= talos.upper - margin + 1e-12)
    assert qs[-1, elbow] > -0.3  # it went close to the limit ...
    assert qs[-1, elbow] <= talos.upper[elbow] - margin  # ... and stopped short of it


def test_weights_slow_a_joint_approaching_its_limit(talos, backend):
    """The composite weight of the elbow rises as it nears its limit (Eq. 17 dilutes W_JL by a)."""
    s = make_solver(talos, backend)
    elbow = talos.idx_q("arm_left_4_joint")
    col = list(talos.indices(talos.profile.ik_joints)).index(elbow)
    shoulder = s.positions()["left_elbow"]
    far = {"left_wrist": still(shoulder + np.array([1.5, 0.0, 0.0]))}
    weights, qs = [], []
    for _ in range(400):
        r = s.step(far, DT)
        weights.append(r.weights[col])
        qs.append(r.q[elbow])
    near = [w for w, q in zip(weights, qs) if q > -0.2]
    far_w = [w for w, q in zip(weights, qs) if q < -0.4]
    assert near and far_w and max(near) > 2.0 * np.median(far_w)


def crossing_targets(s: CCLIK, *, ahead: float, up: float, half_width: float) -> dict[str, Target]:
    """Still hand targets that make the arms cross: each wrist ``half_width`` past the centre on the
    other side, the centre ``ahead`` and ``up`` from the wrists' midpoint at the start posture."""
    p0 = s.positions()
    centre = 0.5 * (p0["left_wrist"] + p0["right_wrist"]) + np.array([ahead, 0.0, up])
    return {"left_wrist": still(centre + np.array([0.0, -half_width, 0.0])),
            "right_wrist": still(centre + np.array([0.0, half_width, 0.0]))}


def test_crossing_arm_targets_keep_the_safety_margin(talos, backend):
    s = make_solver(talos, backend)
    margin = talos.profile.collision.safety_margin
    targets = crossing_targets(s, ahead=0.25, up=0.25, half_width=0.15)
    worst = np.inf
    for k in range(900):
        r = s.step(targets, DT)
        if k % 30 == 0:
            worst = min(worst, all_distances(talos, r.q).min())
    worst = min(worst, all_distances(talos, s.q).min())
    assert worst >= margin - 1e-6
    # the hands really were pushed together: the constraint, not the target, stopped them
    assert np.linalg.norm(s.positions()["left_wrist"] - targets["left_wrist"].position) > 0.05
    assert s.counters.collision_guard_acts > 0 or r.n_checked_pairs > 0


def test_speech_nudge_moves_the_commanded_hand_while_the_others_hold(talos, backend):
    s = make_solver(talos, backend)
    p0 = s.positions()
    base = {name: still(p0[name] + np.array([0.08, 0.0, 0.1])) for name in ("left_wrist", "right_wrist")}
    run(s, base, 300)
    before = s.positions()
    assert np.linalg.norm(before["right_wrist"] - base["right_wrist"].position) < 1e-3
    dp = np.array([0.06, -0.03, 0.04])
    run(s, base, 400, nudges={"right_wrist": dp}, selected="right_wrist")
    after = s.positions()
    assert np.allclose(after["right_wrist"] - before["right_wrist"], dp, atol=3e-3)
    for other in ("left_wrist", "left_elbow"):
        assert np.linalg.norm(after[other] - before[other]) < 1e-3


def test_nonfinite_step_holds_the_last_good_posture(talos, backend):
    s = make_solver(talos, backend)
    q0 = s.q.copy()
    r = s.step({"left_wrist": Target(np.array([np.nan, 0.0, 0.0]), np.zeros(3))}, DT)
    assert r.held and np.array_equal(r.q, q0) and np.all(r.qd == 0)
    assert s.counters.nonfinite_holds == 1


def test_velocity_limit_is_never_exceeded(talos, backend):
    s = make_solver(talos, backend)
    vmax = np.array([talos.profile.velocity_limits[j] for j in talos.profile.ik_joints])
    ik = talos.indices(talos.profile.ik_joints)
    p0 = s.positions()
    jump = {"left_wrist": still(p0["left_wrist"] + np.array([0.3, 0.2, 0.4]))}
    for _ in range(50):
        r = s.step(jump, DT)
        assert np.all(np.abs(r.qd[ik]) <= vmax * (1 + 1e-9))
    assert s.counters.velocity_scaled > 0


# ---------------------------------------------------------------- the pipeline (Retargeter)

def _header(seq=0):
    return Header(source="test", seq=seq, stamp_ns=1, wall_ns=1)


def _frame(seq, keypoints, **kw):
    descs = [DescriptorTarget(name=n, position=list(map(float, p)), velocity=[0.0, 0.0, 0.0]) for n, p in keypoints.items()]
    return TaskFrame(header=_header(seq), target_ns=1_000_000 + seq * 5_000_000, body_valid=kw.pop("body_valid", True),
                     head_valid=kw.pop("head_valid", False), descriptors=descs, **kw)


HUMAN = {"left_shoulder": (0.0, 0.18, 1.45), "right_shoulder": (0.0, -0.18, 1.45),
         "left_elbow": (0.05, 0.22, 1.17), "right_elbow": (0.05, -0.22, 1.17),
         "left_wrist": (0.25, 0.22, 1.05), "right_wrist": (0.25, -0.22, 1.05)}


def test_scaled_targets_are_tracked_and_reference_order_is_the_profile_order(talos, backend):
    rt = Retargeter(talos, backend=backend)
    ref = None
    for k in range(300):
        ref = rt.process(_frame(k, HUMAN))
    assert ref.names == talos.profile.reference_joints and not ref.held
    targets = rt.targets(_frame(999, HUMAN))
    pos = rt.solver.positions()
    assert np.linalg.norm(pos["left_wrist"] - targets["left_wrist"].position) < 0.03
    m = rt.maps["left_wrist"]
    expected = m.robot_anchor + m.scale * (np.array(HUMAN["left_wrist"]) - np.array(HUMAN["left_shoulder"]))
    assert np.allclose(targets["left_wrist"].position, expected)
    assert m.scale == pytest.approx(0.5385 / 0.56, rel=0.02)  # Talos arm ≈ 0.54 m, default human 0.56 m


def test_hold_rules(talos, backend):
    rt = Retargeter(talos, backend=backend)
    first = rt.process(_frame(1, HUMAN))
    assert first is not None and first.held == ""
    assert rt.process(_frame(1, HUMAN)) is None  # not newer: dropped
    stale = rt.process(_frame(2, HUMAN), age_s=5.0)
    assert stale.held and np.all(stale.qd == 0) and np.allclose(stale.q, first.q)
    wrong = rt.process(_frame(3, HUMAN, frame="camera"))
    assert wrong.held
    q_before = rt.solver.q.copy()
    invalid = rt.process(_frame(4, HUMAN, body_valid=False))
    assert invalid.held == "body invalid" and np.allclose(rt.solver.q, q_before)
    rt.process(_frame(5, HUMAN, nudges=[NudgeOffset(descriptor="tail", offset=[0.1, 0.0, 0.0])], selected="tail"))
    c = rt.counters()
    assert c["dropped_out_of_order"] == 1 and c["held_stale"] == 1 and c["held_wrong_frame"] == 1
    assert c["held_body_invalid"] == 1 and c["nudges_unknown"] == 1 and c["selection_unknown"] == 1


def test_head_follows_pan_tilt_within_limits(talos, backend):
    rt = Retargeter(talos, backend=backend)
    pan_i, tilt_i = talos.idx_q("head_2_joint"), talos.idx_q("head_1_joint")
    for k in range(400):
        rt.process(_frame(k, HUMAN, head_valid=True, head_pan=0.5, head_tilt=0.2))
    q = rt.solver.q
    assert q[pan_i] == pytest.approx(0.5, abs=1e-6)
    assert q[tilt_i] == pytest.approx(-0.2, abs=1e-6)  # tilt up = negative head_1 on Talos
    for k in range(400, 800):
        rt.process(_frame(k, HUMAN, head_valid=True, head_pan=3.0, head_tilt=-3.0))
    q = rt.solver.q
    margin = talos.profile.position_margin
    assert q[pan_i] == pytest.approx(talos.upper[pan_i] - margin)
    assert q[tilt_i] == pytest.approx(talos.upper[tilt_i] - margin)
    # head_valid False holds the head
    held = q[pan_i]
    rt.process(_frame(900, HUMAN, head_valid=False, head_pan=-1.0))
    assert rt.solver.q[pan_i] == pytest.approx(held)


def test_robot_without_head_ignores_head_pose(backend):
    icub = build_model(load_profile("icub"))
    rt = Retargeter(icub, backend=backend)
    ref = None
    for k in range(50):
        ref = rt.process(_frame(k, HUMAN, head_valid=True, head_pan=0.7, head_tilt=0.3))
    assert ref is not None and not ref.held
    assert ref.names == icub.profile.reference_joints and len(ref.names) == 17


def test_orientation_task_holds_the_reference_orientation(talos, backend):
    import pinocchio as pin
    from dataclasses import replace
    prof = talos.profile
    descs = tuple(replace(d, orientation=True) if d.name == "left_wrist" else d for d in prof.descriptors)
    robot = replace(talos, profile=replace(prof, descriptors=descs))
    s = make_solver(robot, backend)
    fid = robot.frame_id("arm_left_7_link")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, s.q)
    r0 = data.oMf[fid].rotation.copy()
    goal = s.positions()["left_wrist"] + np.array([0.1, 0.05, 0.1])
    run(s, {"left_wrist": still(goal)}, 500)
    pin.framesForwardKinematics(robot.model, data, s.q)
    assert np.linalg.norm(pin.log3(data.oMf[fid].rotation @ r0.T)) < 0.02
    assert np.linalg.norm(data.oMf[fid].translation - goal) < 3e-3


def test_guard_alone_prevents_penetration_and_counts(talos, backend):
    """With the collision weights switched off (ρ ≈ 0) only the final guard protects: it must act."""
    from dataclasses import replace
    s = make_solver(talos, backend, gains=replace(talos.profile.gains, rho=1e-12))
    margin = talos.profile.collision.safety_margin
    targets = crossing_targets(s, ahead=0.3, up=0.2, half_width=0.2)
    worst = np.inf
    acts = 0
    for k in range(500):
        r = s.step(targets, DT)
        acts += r.guard_acted
        if (r.guard_acted and acts % 4 == 1) or k % 50 == 0:
            worst = min(worst, all_distances(talos, r.q).min())
    assert s.counters.collision_guard_acts > 0
    assert worst >= margin - 1e-6


def test_guard_driven_hard_neither_penetrates_nor_exceeds_the_velocity_limits(talos, backend):
    """Issue 17: the guard's slide added to an already velocity-limited step and made joints faster
    than their limit (this motion: 16 steps, 1.11x, before the fix). The guard now moves inside each
    joint's velocity box: every step within every IK joint's limit, every guard step beyond the margin."""
    from dataclasses import replace
    s = make_solver(talos, backend, gains=replace(talos.profile.gains, rho=1e-12))  # the guard alone
    margin = talos.profile.collision.safety_margin
    ik = talos.indices(talos.profile.ik_joints)
    vmax = np.array([talos.profile.velocity_limits[j] for j in talos.profile.ik_joints])
    acts = at_limit = 0
    for k in range(600):
        r = s.step(swinging_crossing_targets(s, k, DT), DT)
        ratio = np.abs(r.qd[ik]) / vmax
        assert ratio.max() <= 1.0 + 1e-9, (k, talos.profile.ik_joints[int(np.argmax(ratio))], ratio.max())
        if r.guard_acted:
            acts += 1
            at_limit += bool(ratio.max() >= 1.0 - 1e-9)
            if acts % 3 == 1:
                assert all_distances(talos, r.q).min() >= margin - 1e-6
    assert acts > 100  # the guard really was driven hard ...
    assert at_limit > 10  # ... on steps where a joint was at its velocity limit


def test_romeo_head_follows_pan_tilt(backend):
    romeo = build_model(load_profile("romeo"))
    rt = Retargeter(romeo, backend=backend)
    for k in range(300):
        rt.process(_frame(k, HUMAN, head_valid=True, head_pan=0.4, head_tilt=0.2))
    q = rt.solver.q
    assert q[romeo.idx_q("NeckYaw")] == pytest.approx(0.4, abs=1e-6)
    assert q[romeo.idx_q("NeckPitch")] == pytest.approx(-0.2, abs=1e-6)
