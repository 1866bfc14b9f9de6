"""The MuJoCo model of the Talos profile: joints, actuators, locking, collision pairs, dynamics.

Dynamics are checked against Pinocchio on the reduced model (kagami.robot) of the same profile:
the mass matrix and gravity torques must agree (same URDF, same locked legs, same base).
"""

from __future__ import annotations

from functools import lru_cache

import mujoco
import numpy as np
import pytest

from kagami.robot import load_profile
from kagami.sim.model import build_model


@lru_cache(maxsize=None)
def _models(robot: str):
    """(profile, sim model without passive joint effects, the reduced Pinocchio model), built once."""
    from kagami.robot import build_model as build_pinocchio

    profile = load_profile(robot)
    return profile, build_model(profile, passive=False), build_pinocchio(profile)


@pytest.fixture(scope="module")
def profile():
    return load_profile("talos")


@pytest.fixture(scope="module")
def sim(profile):
    return build_model(profile)


def test_joints_and_actuators_follow_the_profile(profile, sim):
    m = sim.model
    assert sim.joints == profile.active_joints
    fingers = [mj.name for h in profile.hands.values() for mj in h.mimic]
    assert len(fingers) == 12  # Talos: 6 mimic finger joints per gripper (fixed in talos_reduced.urdf)
    # legs locked: only active joints and the sim-only finger hinges remain; only active joints are actuated
    assert m.nu == len(profile.active_joints) == m.njnt - len(fingers) == m.nv - len(fingers)
    for name in profile.locked_joints:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) == -1
    for i, name in enumerate(sim.joints):
        a = profile.actuators[name]
        act = m.actuator(name)
        assert act.trnid[0] == m.joint(name).id
        assert act.gainprm[0] == pytest.approx(a.kp_position)
        assert act.biasprm[1] == pytest.approx(-a.kp_position)
        assert act.biasprm[2] == pytest.approx(-a.kv_velocity)
        assert tuple(act.forcerange) == pytest.approx((-a.torque_limit, a.torque_limit))
        assert sim.lower[i] < sim.upper[i]
    assert m.opt.timestep == pytest.approx(0.001)
    assert set(sim.hands) == set(profile.hands)


def test_every_urdf_link_is_a_body_and_the_base_is_welded(sim):
    m = sim.model
    for link in ("base_link", "arm_left_7_link", "gripper_left_fingertip_1_link", "leg_left_6_link"):
        assert sim.body_id(link) > 0
    with pytest.raises(KeyError):
        sim.body_id("no_such_link")
    assert m.body("base_link").parentid[0] == 0 and m.body("base_link").jntnum[0] == 0


@pytest.mark.parametrize("robot", ["talos", "icub", "g1"])
def test_self_collision_pairs_match_retargets_model(robot):
    profile, sim, rm = _models(robot)
    theirs = {frozenset((p.link_a, p.link_b)) for p in rm.pairs}
    ours = {frozenset(p) for p in sim.self_pairs}
    assert ours == theirs
    assert sim.model.npair == 0
    # the pairs MuJoCo can collide are exactly these: every other link pair is excluded
    m = sim.model
    excluded = {frozenset((m.body(int(s >> 16)).name, m.body(int(s & 0xFFFF)).name)) for s in m.exclude_signature}
    links = sorted({m.body(int(m.geom_bodyid[g])).name for g in range(m.ngeom)})
    for i, a in enumerate(links):
        for b in links[i + 1:]:
            ia, ib = m.body(a).id, m.body(b).id
            parent_child = m.body_parentid[ia] == ib or m.body_parentid[ib] == ia
            collides = not parent_child and frozenset((a, b)) not in excluded
            assert collides == (frozenset((a, b)) in ours), (a, b)
    if robot != "talos":
        return
    nos = build_model(profile, self_collision=False)
    assert nos.self_pairs == () and nos.model.nexclude == 0
    for g in range(nos.model.ngeom):
        assert not (nos.model.geom_contype[g] & nos.model.geom_conaffinity[g])


@pytest.mark.parametrize("robot,seed", [("talos", 0), ("talos", 1), ("icub", 0), ("g1", 0)])
def test_mass_matrix_and_gravity_match_pinocchio(robot, seed):
    import pinocchio as pin

    profile, sim, rm = _models(robot)
    rng = np.random.default_rng(seed)
    q = rng.uniform(np.maximum(sim.lower, -1.5), np.minimum(sim.upper, 1.5))
    data = mujoco.MjData(sim.model)
    data.qpos[sim.qpos_adr] = q
    mujoco.mj_forward(sim.model, data)
    M = np.zeros((sim.model.nv, sim.model.nv))
    mujoco.mj_fullM(sim.model, data, M)
    idx = rm.indices(sim.joints)
    qp = rm.q_reference.copy()
    qp[idx] = q
    pd = rm.model.createData()
    Mp = pin.crba(rm.model, pd, qp)
    Mp = np.triu(Mp) + np.triu(Mp, 1).T
    d = sim.dof_adr
    np.testing.assert_allclose(M[np.ix_(d, d)], Mp[np.ix_(idx, idx)], atol=1e-6, rtol=1e-5)
    g = pin.computeGeneralizedGravity(rm.model, pd, qp)
    np.testing.assert_allclose(data.qfrc_bias[d], g[idx], atol=1e-6, rtol=1e-5)
    # Coriolis/centrifugal + gravity at a velocity: MuJoCo's bias force == Pinocchio's RNEA(q, v, 0)
    v = rng.uniform(-2.0, 2.0, len(q))
    data.qvel[sim.dof_adr] = v
    mujoco.mj_forward(sim.model, data)
    vp = np.zeros(rm.model.nv)
    vp[idx] = v
    np.testing.assert_allclose(data.qfrc_bias[d], pin.rnea(rm.model, pd, qp, vp, np.zeros(rm.model.nv))[idx],
                               atol=1e-6, rtol=1e-5)


def test_scene_adds_objects_that_rest_on_the_table(profile):
    sim = build_model(profile, scene=True)
    assert sim.objects == ("cube", "can", "ball")
    data = sim.initial_data()
    z0 = {o: data.xpos[sim.model.body(o).id][2] for o in sim.objects}
    mujoco.mj_step(sim.model, data, nstep=500)
    for o in sim.objects:
        bid = sim.model.body(o).id
        assert bid not in sim.robot_bodies
        assert abs(data.xpos[bid][2] - z0[o]) < 0.01  # settled on the table, did not fall through
    assert set(sim.self_pairs) == set(build_model(profile).self_pairs)  # the scene adds no robot pairs


def test_invalid_timestep_is_rejected(profile):
    with pytest.raises(ValueError):
        build_model(profile, timestep=0.0)
