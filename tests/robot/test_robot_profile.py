"""Robot profiles: loading, errors, and the reduced models of three real robots."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from kagami.retarget.collision import all_distances
from kagami.robot import ActuatorParams, ProfileError, build_model, list_profiles, load_profile

PROFILES = Path(__file__).resolve().parents[2] / "robot/kagami/robot/profiles"


def test_shipped_profiles_are_listed():
    assert {"talos", "g1", "icub", "romeo"} <= set(list_profiles())


def test_unknown_robot_lists_known_ones():
    with pytest.raises(ProfileError) as err:
        load_profile("nao")
    assert "talos" in str(err.value) and "g1" in str(err.value) and "icub" in str(err.value)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ProfileError, match="does not exist"):
        load_profile(str(tmp_path / "none.toml"))


def test_talos_profile_contents():
    p = load_profile("talos")
    assert p.urdf_path.is_file() and p.urdf_path.name == "talos_reduced.urdf"
    assert p.srdf_path is not None and p.srdf_path.is_file()
    assert any((d / "example-robot-data").is_dir() for d in p.package_dirs)
    assert p.base == "fixed"
    assert len(p.ik_joints) == 16  # torso 2 + 2 x 7 arms
    assert p.head_joints.pan == "head_2_joint" and p.head_joints.tilt == "head_1_joint"
    assert set(p.hands) == {"left", "right"}
    assert p.hands["left"].at(0.0) == (0.0,) and p.hands["left"].at(1.0) == (-1.0,)
    assert set(p.locked_joints) == {f"leg_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 7)}
    # actuators: group defaults resolved per joint, per-joint overrides applied
    assert p.actuators["arm_left_6_joint"] == ActuatorParams(40.0, 1.0, 7.0)
    assert p.actuators["arm_left_2_joint"].torque_limit == 22.0
    assert p.actuators["arm_left_1_joint"].torque_limit == 45.0
    # every active joint has a unit, and so does every locked one (the floating-base sim's legs)
    assert set(p.actuators) == set(p.active_joints) | set(p.locked_joints)
    assert p.actuators["leg_left_4_joint"] == ActuatorParams(6000.0, 120.0, 300.0)  # knee: URDF effort 300
    assert p.actuators["leg_right_1_joint"].torque_limit == 100.0 and p.actuators["leg_right_3_joint"].torque_limit == 160.0
    # velocity limits: URDF value, capped by velocity_max
    assert p.velocity_limits["arm_left_5_joint"] == pytest.approx(1.95)
    assert p.velocity_limits["torso_1_joint"] == pytest.approx(3.0)


@pytest.mark.parametrize("name", ["talos", "g1", "icub", "romeo"])
def test_reduced_model_of_each_robot(name):
    p = load_profile(name)
    rm = build_model(p)
    assert [rm.model.names[j] for j in range(1, rm.model.njoints)] == sorted(
        p.active_joints, key=lambda j: rm.model.getJointId(j))
    assert set(rm.model.names[1:]) == set(p.active_joints)
    assert rm.model.nq == len(p.active_joints)
    assert np.all(rm.q_reference >= rm.lower) and np.all(rm.q_reference <= rm.upper)
    for d in p.descriptors:
        rm.frame_id(d.frame)
        rm.frame_id(d.robot_anchor)
    assert len(rm.pairs) > 50
    # hulls, not raw meshes, in the loop
    import coal
    assert not any(isinstance(o.geometry, coal.BVHModelBase) for o in rm.collision_model.geometryObjects)
    # every kept pair is clear of the safety margin at the reference posture
    assert all_distances(rm, rm.q_reference).min() > p.collision.safety_margin


def test_robots_without_head_joints():
    for name in ("g1", "icub"):
        assert load_profile(name).head_joints.joints == ()


def test_legs_locked_at_standing_posture():
    p = load_profile("talos")
    rm = build_model(p)
    data = rm.model.createData()
    pin.framesForwardKinematics(rm.model, data, rm.q_reference)
    sole = data.oMf[rm.frame_id("left_sole_link")].translation
    # half-sitting: knees bent, soles about 1.02 m under the base (SRDF root height 1.01927)
    assert sole[2] == pytest.approx(-1.019, abs=0.01)


def _write(tmp_path, text):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return str(path)


def test_profile_from_path_and_validation(tmp_path):
    base = (PROFILES / "talos.toml").read_text()
    p = load_profile(_write(tmp_path, base.replace('name = "talos"', 'name = "mytalos"')))
    assert p.name == "mytalos"
    with pytest.raises(ProfileError, match="not in talos_reduced.urdf"):
        load_profile(_write(tmp_path, base.replace('"torso_1_joint", "torso_2_joint",', '"torso_9_joint",')))
    with pytest.raises(ProfileError, match="unknown scaling group"):
        load_profile(_write(tmp_path, base.replace('scale = "left_arm"', 'scale = "nope"', 1)))
    with pytest.raises(ProfileError, match="invalid TOML"):
        load_profile(_write(tmp_path, base + "\n[[["))
    with pytest.raises(ProfileError, match="unknown gains"):
        load_profile(_write(tmp_path, base.replace("[gains]", "[gains]\nlamda = 1.0")))


def test_fitted_capsule_contains_its_points():
    from kagami.robot.geometry import fit_capsule
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(400, 3)) * np.array([0.02, 0.03, 0.15]) + np.array([0.1, -0.2, 0.3])
    centre, axis, radius, half = fit_capsule(pts)
    rel = pts - centre
    t = np.clip(rel @ axis, -half, half)
    dist = np.linalg.norm(rel - np.outer(t, axis), axis=1)
    assert np.all(dist <= radius + 1e-9)
    assert abs(axis[2]) > 0.9  # along the long direction


def test_capsule_profile_builds_capsules():
    import coal
    from dataclasses import replace
    p = load_profile("icub")
    rm = build_model(replace(p, collision=replace(p.collision, geometry="capsule")))
    assert all(isinstance(o.geometry, coal.Capsule) for o in rm.collision_model.geometryObjects
               if not isinstance(o.geometry, (coal.Box, coal.Sphere, coal.Cylinder)))
    assert all_distances(rm, rm.q_reference).min() > p.collision.safety_margin


def test_hand_mimic_finger_joints_from_the_urdf(tmp_path):
    """``[hands.<side>] mimic = true``: the URDF's joints with <mimic joint=gripper_*> (fixed in
    talos_reduced.urdf) are listed for the sim; the reduced kinematic model is unchanged."""
    p = load_profile("talos")
    right = {m.name: m for m in p.hands["right"].mimic}
    assert len(right) == 6 and all(m.driver == "gripper_right_joint" for m in right.values())
    tip = right["gripper_right_fingertip_3_joint"]
    assert (tip.child, tip.multiplier, tip.offset, tip.axis) == ("gripper_right_fingertip_3_link", -1.0, 0.0, (1.0, 0.0, 0.0))
    assert right["gripper_right_inner_double_joint"].multiplier == 1.0
    assert all(m.driver == "gripper_left_joint" for m in p.hands["left"].mimic)
    rm = build_model(p)
    assert "gripper_right_fingertip_3_joint" not in list(rm.model.names) and rm.model.nq == len(p.active_joints)  # rigid fingers
    base = (PROFILES / "talos.toml").read_text()
    off = load_profile(_write(tmp_path, re.sub(r"mimic = true.*\n", "", base)))
    assert off.hands["right"].mimic == () and off.hands["left"].mimic == ()
    with pytest.raises(ProfileError, match="hands.right.mimic must be true or false"):
        load_profile(_write(tmp_path, base.replace('closed = [-1.0]\nmimic = true\n', 'closed = [-1.0]\nmimic = "yes"\n')))
    with pytest.raises(ProfileError, match="no joint with <mimic"):
        load_profile(_write(tmp_path, base.replace('joints = ["gripper_right_joint"]', 'joints = ["head_1_joint"]')))


@pytest.mark.parametrize("table,key", [("hands.right", "mimc"), ("collision", "safety_marign"), ("head", "pann")])
def test_a_misspelt_key_is_an_error_not_a_silent_default(tmp_path, table, key):
    import tomllib

    from kagami.robot import ProfileError, load_profile, parse_profile
    src = load_profile("talos").source
    data = tomllib.loads(src.read_text())
    node = data
    for part in table.split("."):
        node = node[part]
    node[key] = True
    with pytest.raises(ProfileError, match=key):
        parse_profile(data, src)
