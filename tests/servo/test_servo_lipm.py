"""The LIPM balance step (kagami.servo.lipm; unfinished: not wired): support polygon, ZMP, capture
point and the DCM tracker against their definitions and finite differences, and the whole-body CoM
from Pinocchio against the floating-base sim's ground truth (real MuJoCo)."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.servo.lipm import (GRAVITY, BalanceGains, balance_step, capture_point, clamp_to_polygon, margin,
                               support_polygon, zmp)

SQUARE = np.array([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]])


def test_support_polygon_is_the_convex_hull_counter_clockwise():
    rng = np.random.default_rng(0)
    inner = rng.uniform(-0.09, 0.09, (30, 2))
    hull = support_polygon(np.vstack([inner, SQUARE, [[0.1, 0.0]]]))  # a point on an edge is dropped
    assert len(hull) == 4 and {tuple(p) for p in hull} == {tuple(p) for p in SQUARE}
    area2 = np.sum(hull[:, 0] * np.roll(hull[:, 1], -1) - np.roll(hull[:, 0], -1) * hull[:, 1])
    assert area2 == pytest.approx(2 * 0.04)  # positive: counter-clockwise
    with pytest.raises(ValueError):
        support_polygon([[0, 0], [1, 1], [2, 2]])  # collinear: no area
    with pytest.raises(ValueError):
        support_polygon([[0, 0], [1, np.nan], [2, 0]])


def test_margin_is_the_signed_distance_to_the_edges():
    assert margin(SQUARE, [0.0, 0.0]) == pytest.approx(0.1)
    assert margin(SQUARE, [0.05, 0.08]) == pytest.approx(0.02)
    assert margin(SQUARE, [0.15, 0.0]) == pytest.approx(-0.05)
    assert margin(SQUARE, [0.13, 0.14]) == pytest.approx(-np.hypot(0.03, 0.04))  # nearest is a corner


def test_clamp_gives_the_nearest_point_of_the_shrunk_polygon():
    rng = np.random.default_rng(1)
    poly = support_polygon(rng.uniform(-0.15, 0.15, (12, 2)))
    grid = np.stack(np.meshgrid(np.linspace(-0.2, 0.2, 401), np.linspace(-0.2, 0.2, 401)), -1).reshape(-1, 2)
    a, e = poly, np.roll(poly, -1, axis=0) - poly  # convex, counter-clockwise: inside = left of every edge
    depth = np.min((e[:, 0] * (grid[:, None, 1] - a[:, 1]) - e[:, 1] * (grid[:, None, 0] - a[:, 0]))
                   / np.linalg.norm(e, axis=1), axis=1)
    allowed = grid[depth >= 0.02]
    for x in rng.uniform(-0.3, 0.3, (15, 2)):
        c = clamp_to_polygon(poly, x, inset=0.02)
        if margin(poly, x) >= 0.02:
            np.testing.assert_array_equal(c, x)
            continue
        assert margin(poly, c) == pytest.approx(0.02, abs=1e-9)
        best = np.min(np.linalg.norm(allowed - x, axis=1))  # brute force, 1 mm grid
        assert np.linalg.norm(c - x) <= best + 1e-9 and np.linalg.norm(c - x) >= best - 1.5e-3


def test_zmp_of_an_lipm_trajectory_is_its_pivot():
    """The LIPM's closed-form motion about a fixed ZMP p, differentiated twice by finite
    differences, gives back p; a CoM at rest has its ZMP below it."""
    z = 0.9
    w = np.sqrt(GRAVITY / z)
    p, c0, v0 = np.array([0.02, -0.01]), np.array([0.05, 0.03]), np.array([-0.1, 0.05])
    h = 1e-4
    for t in (0.0, 0.3, 0.7):
        c = [p + (c0 - p) * np.cosh(w * s) + v0 / w * np.sinh(w * s) for s in (t - h, t, t + h)]
        acc = (c[0] - 2 * c[1] + c[2]) / h ** 2
        np.testing.assert_allclose(zmp(np.append(c[1], z), acc, z), p, atol=1e-5)
    np.testing.assert_allclose(zmp([0.03, 0.04, z], [0, 0], z), [0.03, 0.04])


def test_the_capture_point_diverges_from_the_zmp_at_rate_omega():
    """Along LIPM motions (closed form, any fixed ZMP p), finite differences give xi' = omega (xi - p):
    a ZMP at the capture point stops it, and the CoM then comes to rest there."""
    z, h = 0.9, 1e-5
    w = np.sqrt(GRAVITY / z)
    c0, v0 = np.array([0.0, 0.01]), np.array([0.2, -0.1])

    def motion(p, t):
        c = p + (c0 - p) * np.cosh(w * t) + v0 / w * np.sinh(w * t)
        v = (c0 - p) * w * np.sinh(w * t) + v0 * np.cosh(w * t)
        return c, v

    for p in (np.array([0.03, -0.02]), capture_point(np.append(c0, z), v0, z)):
        for t in (0.1, 0.5):
            xi = [capture_point(np.append(c, z), v, z) for c, v in (motion(p, t - h), motion(p, t + h))]
            c, v = motion(p, t)
            np.testing.assert_allclose((xi[1] - xi[0]) / (2 * h), w * (capture_point(np.append(c, z), v, z) - p),
                                       atol=1e-6)
    stop = capture_point(np.append(c0, z), v0, z)
    c, v = motion(stop, 3.0)
    np.testing.assert_allclose(c, stop, atol=1e-5)
    assert np.linalg.norm(v) < 1e-4


def _closed_loop(c0, v0, z, gains, seconds, dt=1e-3):
    c, v, steps = np.array(c0, float), np.array(v0, float), []
    for _ in range(int(seconds / dt)):
        s = balance_step(np.append(c, z), v, [0.0, 0.0], SQUARE, gains)
        v = v + dt * s.com_acc
        c = c + dt * v
        steps.append((s, c.copy(), v.copy()))
    return steps


def test_dcm_error_decays_at_rate_k_and_the_zmp_stays_inside():
    z, gains = 0.9, BalanceGains(k=3.0, inset=0.02)
    w = np.sqrt(GRAVITY / z)
    v0 = np.array([0.05, 0.02])  # a small push: never limited by the polygon
    xi0 = capture_point([0, 0, z], v0, z)
    steps = _closed_loop([0.0, 0.0], v0, z, gains, 1.0)
    assert not any(s.clamped for s, _, _ in steps)
    for t in (0.25, 0.5, 1.0):
        s, c, v = steps[int(t / 1e-3) - 1]
        xi = c + v / w
        np.testing.assert_allclose(xi, xi0 * np.exp(-gains.k * t), rtol=0.02, atol=1e-5)
    # a large push: the ZMP is limited to 20 mm inside the feet, never outside
    big = _closed_loop([0.0, 0.0], [0.6, 0.0], z, gains, 1.0)
    assert any(s.clamped for s, _, _ in big)
    assert min(margin(SQUARE, s.zmp) for s, _, _ in big) >= 0.02 - 1e-9
    with pytest.raises(ValueError):
        balance_step([0.0, 0.0, -0.1], [0, 0], [0, 0], SQUARE)
    with pytest.raises(ValueError):
        BalanceGains(k=0.0)


# ---------------------------------------------------------------- against the sim's ground truth

@pytest.fixture(scope="module")
def whole_body():
    pytest.importorskip("kagami.sim")
    import pinocchio as pin

    from kagami.robot import load_profile
    from kagami.sim.model import build_model

    profile = load_profile("talos")
    sim = build_model(profile, base="floating")
    model = pin.buildModelFromUrdf(str(profile.urdf_path), pin.JointModelFreeFlyer())
    return sim, model


def _pin_q(sim, model, data) -> np.ndarray:
    """Pinocchio's configuration from MuJoCo's: free joint (quaternion w, x, y, z -> x, y, z, w),
    then every URDF joint by name (MuJoCo's finger hinges are fixed joints in Pinocchio)."""
    q = np.zeros(model.nq)
    base = data.qpos[:7]
    q[:3], q[3:7] = base[:3], [base[4], base[5], base[6], base[3]]
    m = sim.model
    for j in range(2, model.njoints):
        name = model.names[j]
        q[model.idx_qs[j]] = data.qpos[m.jnt_qposadr[m.joint(name).id]]
    return q


def test_whole_body_com_matches_mujoco_and_lies_inside_the_feet(whole_body):
    import mujoco
    import pinocchio as pin

    from kagami.servo.lipm import whole_body_com
    from kagami.sim.physics import Simulator

    sim_model, model = whole_body
    data = model.createData()
    sim = Simulator(sim_model)
    sim.set_targets(sim_model.reference, np.zeros(len(sim_model.joints)))
    sim.advance(1500)
    d, m = sim.data, sim_model.model
    mujoco.mj_forward(m, d)
    com = whole_body_com(model, data, _pin_q(sim_model, model, d))
    truth = d.subtree_com[m.body("base_link").id]
    mass = mujoco.mj_getTotalmass(m)
    assert pin.computeTotalMass(model) == pytest.approx(mass, rel=1e-6)
    np.testing.assert_allclose(com, truth, atol=1e-3)  # measured: 0.004 mm apart
    # support polygon from the soles' footprint on the floor: the CoM stands well inside it
    from kagami.sim.contacts import ground_points

    polygon = support_polygon(ground_points(sim_model, d))
    x, y = polygon[:, 0], polygon[:, 1]
    assert 0.18 < x.max() - x.min() < 0.25 and 0.25 < y.max() - y.min() < 0.35  # two Talos soles side by side
    inside = margin(polygon, com)
    assert inside > 0.08, inside  # measured 97 mm (the CoM 6 mm behind the pelvis, soles 212 mm long)
    step = balance_step(com - [0, 0, m.geom("floor").pos[2]], np.zeros(3), com, polygon)
    np.testing.assert_allclose(step.zmp, com[:2], atol=1e-12)  # at rest on its reference: ZMP below the CoM
    assert step.com_margin == pytest.approx(inside) and not step.clamped
