"""The paper's equations tested as equations: analytic gradients against finite differences,
weights by their defining properties (Eqs. 7-18)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from kagami.retarget import weights as wt
from kagami.retarget.collision import SelfCollision
from kagami.retarget.jacobian import TaskRows, forward, task_jacobian
from kagami.robot import build_model, load_profile


@pytest.fixture(scope="module")
def talos():
    return build_model(load_profile("talos"))


# ---------------------------------------------------------------- Eq. 7: ∇h against h

def test_joint_limit_gradient_is_the_derivative_of_h():
    rng = np.random.default_rng(1)
    lo, hi = np.array([-1.5, 0.0, -2.4]), np.array([0.5, 2.9, 2.4])
    for _ in range(20):
        q = lo + (hi - lo) * rng.uniform(0.05, 0.95, 3)
        grad = wt.joint_limit_gradient(q, lo, hi)
        eps = 1e-6
        for i in range(3):
            e = np.zeros(3)
            e[i] = eps
            fd = (wt.joint_limit_potential(q + e, lo, hi) - wt.joint_limit_potential(q - e, lo, hi)) / (2 * eps)
            assert grad[i] == pytest.approx(fd, rel=1e-5, abs=1e-6)


def test_joint_limit_gradient_zero_at_mid_range_and_unbounded_at_limits():
    lo, hi = np.array([-1.0]), np.array([3.0])
    assert wt.joint_limit_gradient(np.array([1.0]), lo, hi)[0] == pytest.approx(0.0)
    near = [abs(wt.joint_limit_gradient(np.array([3.0 - d]), lo, hi)[0]) for d in (0.5, 0.1, 0.01, 0.001)]
    assert all(b > a for a, b in zip(near, near[1:])) and near[-1] > 1e3


# ---------------------------------------------------------------- Eq. 8: W_JL

def test_w_jl_is_one_at_mid_range_and_when_moving_away():
    lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    mid = wt.joint_limit_gradient(np.array([0.0, 0.0]), lo, hi)
    assert np.allclose(wt.switched_weights(mid, mid), 1.0)
    toward_prev = wt.joint_limit_gradient(np.array([0.80, -0.80]), lo, hi)
    away = wt.joint_limit_gradient(np.array([0.70, -0.70]), lo, hi)  # moved back toward the middle
    assert np.allclose(wt.switched_weights(away, toward_prev), 1.0)


def test_switch_counts_a_rounding_size_change_as_a_tie():
    """Δ|g| = 0 gives 1 + |g| (Eq. 8's >=), also when rounding makes it a hair negative; a real
    decrease still gives 1."""
    g = np.array([2.5, -0.7, 40.0])
    assert np.array_equal(wt.switched_weights(g, g), 1.0 + np.abs(g))
    hair = g * (1.0 - 1e-13)
    assert np.array_equal(wt.switched_weights(hair, g), 1.0 + np.abs(hair))
    assert np.array_equal(wt.switched_weights(g * (1.0 - 1e-6), g), np.ones(3))


def test_w_jl_grows_toward_a_limit():
    lo, hi = np.array([-1.0]), np.array([1.0])
    qs = [0.2, 0.5, 0.8, 0.95, 0.99]
    ws = []
    prev = wt.joint_limit_gradient(np.array([0.0]), lo, hi)
    for q in qs:
        g = wt.joint_limit_gradient(np.array([q]), lo, hi)
        ws.append(wt.switched_weights(g, prev)[0])
        prev = g
    assert all(b > a for a, b in zip(ws, ws[1:]))
    assert ws[0] > 1.0 and ws[-1] == pytest.approx(1.0 + abs(prev[0]))


# ---------------------------------------------------------------- Eqs. 12-13: f and ∂f/∂d

@pytest.mark.parametrize("rho,alpha,beta", [(0.1, 20.0, 1.0), (1.0, 5.0, 2.0), (0.03, 30.0, 0.5)])
def test_collision_potential_derivative_matches_finite_difference(rho, alpha, beta):
    for d in (0.005, 0.02, 0.05, 0.1, 0.3):
        eps = 1e-7
        fd = (wt.collision_potential(d + eps, rho, alpha, beta) - wt.collision_potential(d - eps, rho, alpha, beta)) / (2 * eps)
        assert wt.collision_potential_derivative(d, rho, alpha, beta) == pytest.approx(fd, rel=1e-5)


def test_collision_potential_shape():
    f = [wt.collision_potential(d, 0.1, 20.0, 1.0) for d in (0.001, 0.01, 0.1, 1.0)]
    assert all(a > b for a, b in zip(f, f[1:]))  # maximum at d -> 0, decays with d
    assert f[-1] < 1e-9


# ---------------------------------------------------------------- Eqs. 16-18: composite W

def test_composite_weights_follow_eqs_16_to_18():
    w_jl = np.array([1.0, 3.0, 1.0])
    pairs = [np.array([1.0, 1.0, 5.0]), np.array([1.0, 3.0, 1.0])]
    a = 1.0 / 3.0
    expected = a * w_jl + (1 - a) * (pairs[0] + pairs[1]) / 2
    assert np.allclose(wt.composite_weights(w_jl, pairs), expected)
    assert wt.composite_index(0) == 1.0 and wt.composite_index(4) == pytest.approx(0.2)
    assert np.allclose(wt.composite_weights(w_jl, []), w_jl)  # no pair checked: a = 1


# ---------------------------------------------------------------- Eq. 4: task Jacobian

def test_task_jacobian_against_finite_differences(talos):
    model = talos.model
    data = model.createData()
    ik = talos.indices(talos.profile.ik_joints)
    tasks = [TaskRows("lw", talos.frame_id("arm_left_7_link"), True, True),
             TaskRows("re", talos.frame_id("arm_right_4_link"), True, False)]
    q = talos.q_reference.copy()
    q[ik] += np.random.default_rng(3).uniform(-0.3, 0.3, len(ik))
    forward(model, data, q)
    J = task_jacobian(model, data, tasks, ik)
    assert J.shape == (9, len(ik))

    def pos(qq):
        d = model.createData()
        pin.framesForwardKinematics(model, d, qq)
        return d.oMf[tasks[0].frame_id], d.oMf[tasks[1].frame_id].translation.copy()

    eps = 1e-6
    for c, i in enumerate(ik):
        e = np.zeros(model.nq)
        e[i] = eps
        (m1, p1), (m0, p0) = pos(q + e), pos(q - e)
        omega = pin.log3(m1.rotation @ m0.rotation.T) / (2 * eps)
        col = np.concatenate([omega, (m1.translation - m0.translation) / (2 * eps), (p1 - p0) / (2 * eps)])
        assert np.allclose(J[:, c], col, atol=1e-6)


# ---------------------------------------------------------------- Eq. 10: ∂d/∂q against coal

def _point_jacobian(model, data, joint, point):
    """Linear Jacobian of a point rigidly attached to ``joint`` (world frame), written independently."""
    J = pin.getJointJacobian(model, data, joint, pin.LOCAL_WORLD_ALIGNED)
    r = point - data.oMi[joint].translation
    return J[:3] - pin.skew(r) @ J[3:]


def test_distance_gradient_matches_paper_formula_and_coal_finite_differences(talos):
    model = talos.model
    ik = talos.indices(talos.profile.ik_joints)
    sc = SelfCollision(talos, ik)
    for req in sc.gdata.distanceRequests:
        req.gjk_tolerance = 1e-10
    data = model.createData()
    q = talos.q_reference.copy()
    q[ik] += np.random.default_rng(0).uniform(-0.2, 0.2, len(ik))
    pin.computeJointJacobians(model, data, q)
    near = sc.distances(data, np.arange(sc.n_pairs), within=0.1)
    assert len(near) >= 5
    G = sc.gradients(data, near)

    # the paper's Eq. 10: (1/d) [J_a^T (p_a - p_b) + J_b^T (p_b - p_a)]
    for i in range(len(near)):
        k, d = near.pairs[i], near.distance[i]
        if d < 1e-3:
            continue
        pa, pb = near.p_a[i], near.p_b[i]
        Ja = _point_jacobian(model, data, int(sc.joint_of[sc.pair_a[k]]), pa)[:, ik]
        Jb = _point_jacobian(model, data, int(sc.joint_of[sc.pair_b[k]]), pb)[:, ik]
        paper = (Ja.T @ (pa - pb) + Jb.T @ (pb - pa)) / d
        assert np.allclose(G[i], paper, atol=1e-9)

    # and against the numerical derivative of coal's distance
    def dist(qq):
        dd = model.createData()
        pin.forwardKinematics(model, dd, qq)
        return sc.distances(dd, near.pairs).distance

    eps = 1e-5
    for c, j in enumerate(ik):
        e = np.zeros(model.nq)
        e[j] = eps
        fd = (dist(q + e) - dist(q - e)) / (2 * eps)
        assert np.allclose(G[:, c], fd, atol=1e-5)


def test_distance_change_bounds_hold(talos):
    """The broad-phase motion bound really bounds how much any pair's exact distance changes."""
    ik = talos.indices(talos.profile.ik_joints)
    sc = SelfCollision(talos, ik)
    from kagami.retarget.collision import all_distances
    rng = np.random.default_rng(5)
    model = talos.model
    for _ in range(15):
        q0 = talos.q_reference.copy()
        q0[ik] += rng.uniform(-0.4, 0.4, len(ik))
        q0 = np.clip(q0, talos.lower, talos.upper)
        q1 = np.clip(q0 + rng.normal(0, 0.05, model.nq), talos.lower, talos.upper)
        d0, d1 = all_distances(talos, q0), all_distances(talos, q1)
        change = np.abs(d1 - d0)
        assert np.all(change <= sc.motion_bound(q1 - q0) + 1e-6)


def test_motion_bound_holds_on_a_robot_with_unaligned_revolute_axes():
    """iCub's URDF has joints about arbitrary axes (Pinocchio's RevoluteUnaligned): the reach of
    each joint is measured from that axis, and the bound still holds."""
    from kagami.retarget.collision import all_distances
    from kagami.robot import build_model, load_profile
    icub = build_model(load_profile("icub"))
    names = {icub.model.joints[k].shortname() for k in range(1, icub.model.njoints)}
    assert "JointModelRevoluteUnaligned" in names
    ik = icub.indices(icub.profile.ik_joints)
    sc = SelfCollision(icub, ik)
    rng = np.random.default_rng(11)
    for _ in range(8):
        q0 = icub.q_reference.copy()
        q0[ik] += rng.uniform(-0.4, 0.4, len(ik))
        q0 = np.clip(q0, icub.lower, icub.upper)
        q1 = np.clip(q0 + rng.normal(0, 0.08, icub.model.nq), icub.lower, icub.upper)
        change = np.abs(all_distances(icub, q1) - all_distances(icub, q0))
        assert np.all(change <= sc.motion_bound(q1 - q0) + 1e-6)


def test_stacked_maps_equal_the_per_descriptor_maps(talos):
    """The vectorized scaling used per frame gives each DescriptorMap.target, whichever subset."""
    from kagami.robot import DescriptorMap, StackedMaps
    rng = np.random.default_rng(2)
    axes = np.array([[-1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]])
    maps = [DescriptorMap(d, float(rng.uniform(0.5, 1.5)), rng.normal(size=3), axes)
            for d in talos.profile.descriptors]
    stacked = StackedMaps.of(maps)
    for rows in ([0, 1, 2, 3][:len(maps)], [1, 3][:len(maps) - 1]):
        p, v, ap, av = (rng.normal(size=(len(rows), 3)) for _ in range(4))
        sp, sv = stacked.targets(rows, p, v, ap, av)
        for k, r in enumerate(rows):
            ep, ev = maps[r].target(p[k], v[k], ap[k], av[k])
            assert np.allclose(sp[k], ep) and np.allclose(sv[k], ev)


# ---------------------------------------------------------------- Eq. 6 with saturation in the null space

def test_saturation_leaves_a_solution_inside_the_box_alone():
    from kagami.retarget.saturation import damped_solve, saturate_in_null_space
    rng = np.random.default_rng(3)
    J, b, w = rng.normal(size=(6, 9)), rng.normal(size=6), rng.uniform(1, 3, 9)
    qd = damped_solve(J, b, w, 0.05)
    out, n_sat = saturate_in_null_space(J, b, w, 0.05, qd, qd - 1, qd + 1, np.ones(9))
    assert n_sat == 0 and np.array_equal(out, qd)


def test_saturated_joints_sit_at_their_bound_and_the_free_ones_solve_eq6_for_the_rest():
    """For random redundant tasks and tight boxes: the result is inside the box; every joint outside
    the free set is at a bound; the free joints are exactly Eq. 6 (same W, λ) for b - J_s q̇_s."""
    from kagami.retarget.saturation import damped_solve, saturate_in_null_space
    rng = np.random.default_rng(4)
    lam = 0.05
    for _ in range(50):
        J, b, w = rng.normal(size=(6, 12)), rng.normal(0, 3, 6), rng.uniform(1, 3, 12)
        vmax = rng.uniform(0.3, 1.0, 12)
        lo, hi = -vmax, vmax * rng.uniform(0.0, 1.0, 12)  # some boxes closed on one side (a limit band)
        qd, n_sat = saturate_in_null_space(J, b, w, lam, damped_solve(J, b, w, lam), lo, hi, vmax)
        assert np.all(qd >= lo - 1e-15) and np.all(qd <= hi + 1e-15)
        sat = np.isclose(qd, lo, rtol=0, atol=1e-15) | np.isclose(qd, hi, rtol=0, atol=1e-15)
        assert n_sat >= 1 and np.count_nonzero(sat) >= n_sat
        free = ~sat
        if free.any():
            rest = damped_solve(J[:, free], b - J[:, sat] @ qd[sat], w[free], lam)
            assert np.allclose(qd[free], rest, rtol=0, atol=1e-12)


def test_saturation_in_the_null_space_meets_the_task_where_uniform_scaling_cannot():
    """J = [1 1], b = 3, |q̇_0| <= 1, |q̇_1| <= 5: Eq. 6 gives (1.5, 1.5); scaling it uniformly to the
    limits gives (1, 1), J q̇ = 2; saturating q̇_0 and re-solving gives (1, 2), the task met."""
    from kagami.retarget.saturation import damped_solve, saturate_in_null_space
    J, b, w, lam = np.array([[1.0, 1.0]]), np.array([3.0]), np.ones(2), 1e-6
    vmax = np.array([1.0, 5.0])
    qd0 = damped_solve(J, b, w, lam)
    assert qd0 == pytest.approx([1.5, 1.5], abs=1e-9)
    qd, n_sat = saturate_in_null_space(J, b, w, lam, qd0, -vmax, vmax, vmax)
    assert n_sat == 1 and qd == pytest.approx([1.0, 2.0], abs=1e-9)
    uniform = qd0 / np.max(np.abs(qd0) / vmax)
    assert (J @ uniform)[0] == pytest.approx(2.0) and (J @ qd)[0] == pytest.approx(3.0, abs=1e-9)
