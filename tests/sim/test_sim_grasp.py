"""The sim's grippers grasp: the profile's mimic finger joints (``[hands.<side>] mimic = true``) close
with the gripper joint, the fingers pinch a scene object and carry it when the arm moves.

Pure MuJoCo on the sim's model (``build_model(profile, scene=True)``), 1 ms steps, no processes.
Ground truth is what ``sim/contacts`` publishes (:func:`kagami.sim.contacts.robot_contacts`,
:func:`kagami.sim.contacts.object_poses`).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from kagami.robot import load_profile
from kagami.sim.contacts import object_poses, robot_contacts
from kagami.sim.model import build_model
from support.grasp import TALOS_RIGHT, pinch_point

TIPS = tuple(f"gripper_right_fingertip_{k}_link" for k in (1, 2, 3))


@pytest.fixture(scope="module")
def profile():
    return load_profile("talos")


@pytest.fixture()
def sim(profile):
    return build_model(profile, scene=True)


def _steps(sim, data, n, hold=None):
    for _ in range(n):
        if hold is not None:
            hold()
        mujoco.mj_step(sim.model, data)


def _close(sim, data, side="right", closure=1.0):
    data.ctrl[sim.actuator_ids[sim.index(f"gripper_{side}_joint")]] = float(sim.hands[side].at(closure)[0])


def _tip_centres(sim, data):
    return [data.geom_xpos[sim.model.geom(f"{t}/0").id].copy() for t in TIPS]


def _finger_contacts(sim, data, obj):
    """Contacts of the right gripper's links with ``obj``: body -> force on the robot body [N]."""
    return {c.body: float(np.linalg.norm(c.force)) for c in robot_contacts(sim, data)
            if c.other == obj and c.body.startswith("gripper_right")}


def _pose(sim, data, obj):
    return next(np.array(p.position) for p in object_poses(sim, data) if p.name == obj)


def test_closing_the_gripper_closes_the_fingers(sim, profile):
    m = sim.model
    data = sim.initial_data()
    mimic = {mj.name: mj for mj in profile.hands["right"].mimic}
    assert {"gripper_right_fingertip_1_joint", "gripper_right_fingertip_3_joint",
            "gripper_right_inner_double_joint"} <= set(mimic)
    tips0 = _tip_centres(sim, data)
    gap0 = np.linalg.norm((tips0[0] + tips0[1]) / 2 - tips0[2])
    _close(sim, data)
    self_contacts = 0
    for _ in range(25):  # 2.5 s: the 1 N·m unit closes at ~0.55 rad/s
        _steps(sim, data, 100)
        self_contacts += sum(1 for c in robot_contacts(sim, data)
                             if c.body.startswith("gripper_right") and c.other.startswith("gripper_right"))
    tips = _tip_centres(sim, data)
    travel = [float(np.linalg.norm(a - b)) for a, b in zip(tips, tips0)]
    gap = float(np.linalg.norm((tips[0] + tips[1]) / 2 - tips[2]))
    q_driver = float(data.qpos[sim.qpos_adr[sim.index("gripper_right_joint")]])
    coupling = max(abs(data.qpos[m.jnt_qposadr[m.joint(n).id]] - (mj.offset + mj.multiplier * q_driver))
                   for n, mj in mimic.items())
    print(f"gripper {q_driver:.3f} rad, fingertip travel {[round(x * 1000) for x in travel]} mm, "
          f"gap {gap0 * 1000:.0f} -> {gap * 1000:.0f} mm, coupling error {coupling:.4f} rad")
    assert q_driver < -0.8
    assert min(travel) > 0.04  # measured 67-87 mm at -0.997 rad (2.5 s)
    assert gap0 - gap > 0.04  # measured 114 -> 38 mm (centres of the fingertip hulls)
    assert coupling < 0.01  # q_finger = offset + multiplier * q_gripper (joint equality)
    assert self_contacts == 0  # fingers do not collide with their own gripper's links
    left = [abs(data.qpos[m.jnt_qposadr[m.joint(n).id]]) for n in ("gripper_left_joint", "gripper_left_fingertip_3_joint")]
    assert max(left) < 0.05  # the left hand stays open (measured 0.013 rad: its soft unit under the fingers' weight)


def test_fingers_pinch_and_lift_the_ball_then_drop_it_when_opened(sim):
    m = sim.model
    data = sim.initial_data()
    ball = m.body("ball").id
    qa, da = m.jnt_qposadr[m.body_jntadr[ball]], m.jnt_dofadr[m.body_jntadr[ball]]
    target = pinch_point(m, data, TALOS_RIGHT)
    data.qpos[qa:qa + 3] = target
    mujoco.mj_forward(m, data)
    assert _finger_contacts(sim, data, "ball") == {}  # placed between the open fingers, untouched

    def hold():  # the ball stays where it was put until the fingers hold it (no gravity yet)
        data.qpos[qa:qa + 3] = target
        data.qvel[da:da + 6] = 0.0

    _close(sim, data)
    _steps(sim, data, 1500, hold)
    q_closed = float(data.qpos[sim.qpos_adr[sim.index("gripper_right_joint")]])
    pinch = _finger_contacts(sim, data, "ball")
    base = m.body("gripper_right_base_link").id

    def in_hand():
        return data.xmat[base].reshape(3, 3).T @ (_pose(sim, data, "ball") - data.xpos[base])

    rel0 = in_hand()
    _steps(sim, data, 1000)  # released: gravity now pulls the ball out of the fingers
    held = _finger_contacts(sim, data, "ball")
    slip = float(np.linalg.norm(in_hand() - rel0))

    hand0, ball0 = data.xpos[base].copy(), _pose(sim, data, "ball")
    a4 = sim.actuator_ids[sim.index("arm_right_4_joint")]
    start = float(data.ctrl[a4])
    for k in range(30):  # bend the elbow 0.6 rad over 2 s: the hand rises
        data.ctrl[a4] = start - 0.6 * min(1.0, (k + 1) / 20)
        _steps(sim, data, 100)
    lift_hand = float(data.xpos[base][2] - hand0[2])
    lift_ball = float(_pose(sim, data, "ball")[2] - ball0[2])
    carried = _finger_contacts(sim, data, "ball")
    slip_lift = float(np.linalg.norm(in_hand() - rel0))

    _close(sim, data, closure=0.0)
    _steps(sim, data, 1500)
    dropped = float(ball0[2] + lift_ball - _pose(sim, data, "ball")[2])
    print(f"closed on the ball at {q_closed:.3f} rad; grip {sum(pinch.values()):.1f} N on {sorted(pinch)}; "
          f"held {sum(held.values()):.1f} N, slip {slip * 1000:.1f} mm in 1 s; lift: hand {lift_hand * 1000:.0f} mm, "
          f"ball {lift_ball * 1000:.0f} mm, {sum(carried.values()):.1f} N, slip {slip_lift * 1000:.1f} mm; "
          f"opened: ball fell {dropped * 1000:.0f} mm")
    assert -0.7 < q_closed < -0.2  # stopped by the ball, not at the closed target (-1.0); measured -0.37
    opposed = {"gripper_right_fingertip_3_link", "gripper_right_inner_single_link"}
    assert set(held) & opposed and set(held) - opposed  # pinched from both sides
    assert sum(held.values()) > 5.0  # measured 15 N (the ball weighs 0.8 N)
    assert slip < 0.015  # measured 6.4 mm
    assert lift_hand > 0.05  # measured 76 mm
    assert lift_ball > 0.7 * lift_hand  # measured 62 mm
    assert slip_lift < 0.025 and sum(carried.values()) > 5.0  # measured 12 mm, 21 N
    assert dropped > 0.1  # opened: nothing holds it any more (it falls to the table or floor)


def test_scene_bin_stands_on_the_table_clear_of_the_objects(sim):
    """The bin (moved within the arm's reach, kagami.sim.scene.BIN_CENTER) stands on the table top and
    leaves every graspable object at least 4 cm of room (the open gripper around the ball)."""
    from kagami.sim.scene import BIN_CENTER, BIN_HALF, TABLE_CENTER, TABLE_HALF

    model = sim.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert all(abs(BIN_CENTER[k] - TABLE_CENTER[k]) + BIN_HALF[k] < TABLE_HALF[k] for k in (0, 1))
    bins = [g for g in range(model.ngeom) if (model.geom(g).name or "").startswith("bin/")]
    objs = [g for g in range(model.ngeom) if (model.geom(g).name or "").startswith("obj/")]
    assert len(bins) == 5 and len(objs) == 3
    top = model.geom("table/top").id
    assert mujoco.mj_geomDistance(model, data, bins[0], top, 0.01, None) == pytest.approx(0.0, abs=1e-4)
    for o in objs:
        for b in bins:
            gap = mujoco.mj_geomDistance(model, data, o, b, 1.0, None)
            assert gap > 0.04, f"{model.geom(o).name} is {gap * 1e3:.0f} mm from {model.geom(b).name}"
