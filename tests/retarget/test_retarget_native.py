"""The compiled CCLIK step against the Python reference, on real robot models.

The Python step (kagami.retarget.cclik) is the specification; the compiled one
(services/retarget/native) must compute the same step from the same state, on every code path:
tracking, speech selection and nudges, head joints, limit clamps, velocity scaling, the collision
guard. Over a whole clip the two may drift apart a little (coal's nearest points of two parallel
faces are not unique, so rounding picks other witness points and normals), but never in quality.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from kagami.clip.track import retarget_track
from kagami.retarget import cclik
from kagami.retarget import weights as wt
from kagami.retarget.cclik import CCLIK, Target
from kagami.retarget.collision import all_distances
from kagami.retarget.native import NATIVE_ERROR, NativeCCLIK, make_solver, native_setup
from kagami.robot import build_model, load_profile
from support.motions import swinging_crossing_targets

DT = 0.005
GJK_TOL = 2e-6
"""coal's GJK stops within about a micrometre of the distance: two calls on postures equal but for
rounding may end that far apart."""
MOCAP = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mocap"


@pytest.fixture(scope="module")
def talos():
    return build_model(load_profile("talos"))


def test_the_compiled_step_is_installed():
    assert NATIVE_ERROR is None, NATIVE_ERROR


def test_the_compiled_step_takes_its_constants_from_python_and_refuses_a_setup_without_them(talos):
    from kagami.retarget_native import _cclik
    s = NativeCCLIK(talos)
    setup, g, coll = s._native.setup, s.gains, talos.profile.collision
    assert (setup.min_distance, setup.switch_tie) == (wt.MIN_DISTANCE, wt.SWITCH_TIE)
    assert (setup.guard_tolerance, setup.guard_overshoot, setup.band_tolerance, setup.min_gradient_norm2,
            setup.guard_slides, tuple(setup.guard_shrink)) == (cclik.GUARD_TOLERANCE, cclik.GUARD_OVERSHOOT,
                                                               cclik.BAND_TOLERANCE, cclik.MIN_GRADIENT_NORM2,
                                                               cclik.GUARD_SLIDES, cclik.GUARD_SHRINK)
    assert (setup.kp, setup.damping, setup.selection_hold_weight) == (g.kp, g.damping, g.selection_hold_weight)
    assert (setup.activation_distance, setup.safety_margin) == (coll.activation_distance, coll.safety_margin)
    assert setup.ik == s.ik.tolist() and np.array_equal(setup.lo_clamp, s.lo_clamp)
    texts = talos.model.saveToString(), talos.collision_model.saveToString()
    unset = native_setup(s)
    unset.switch_tie = float("nan")
    with pytest.raises(ValueError, match="must be set"):
        _cclik.Step(*texts, unset)
    assert _cclik.Step(*texts, native_setup(s)).n_pairs == s.collision.n_pairs


def random_posture(robot, rng, clearance=0.015):
    """Reference posture with the IK and head joints drawn inside their limits, at least
    ``clearance`` from self-collision (inside a penetration the witness points of coal's EPA are
    not unique: rounding alone picks others)."""
    prof = robot.profile
    idx = robot.indices(prof.ik_joints + prof.head_joints.joints)
    if robot.pairs:  # (G1's hands keep some pairs at 9.5 mm in every posture)
        clearance = min(clearance, all_distances(robot, robot.q_reference).min() - 1e-6)
    for _ in range(200):
        q = robot.q_reference.copy()
        q[idx] = rng.uniform(robot.lower[idx], robot.upper[idx])
        if not robot.pairs or all_distances(robot, q).min() >= clearance:
            return q
    raise AssertionError("no collision-free posture drawn")


def same_step(ra, rb) -> bool:
    """Assert two StepResults agree; False (nothing asserted) when coal picked other nearest points
    for a pair at the start (two parallel faces: the witness is not unique, rounding chooses)."""
    assert sorted(ra.near.pairs.tolist()) == sorted(rb.near.pairs.tolist())
    ia, ib = np.argsort(ra.near.pairs), np.argsort(rb.near.pairs)
    assert np.allclose(ra.near.distance[ia], rb.near.distance[ib], rtol=0, atol=GJK_TOL)
    witness = np.concatenate([ra.near.p_a[ia] - rb.near.p_a[ib], ra.near.p_b[ia] - rb.near.p_b[ib]])
    if len(witness) and np.abs(witness).max() > 1e-9:
        return False
    # The guard corrects q from distances that coal computes only to GJK_TOL: where it acted, q agrees
    # to that (seen: 5e-8 rad on an AMD EPYC, whose OpenBLAS kernels round otherwise than Intel's).
    q_tol = GJK_TOL if ra.guard_acted else 1e-9
    assert np.allclose(ra.q, rb.q, rtol=0, atol=q_tol)
    assert np.allclose(ra.qd, rb.qd, rtol=0, atol=max(1e-6, q_tol / DT))
    assert np.allclose(ra.qdd, rb.qdd, rtol=0, atol=max(1e-3, q_tol / DT**2))
    assert np.allclose(ra.weights, rb.weights, rtol=1e-9, atol=1e-9)
    assert (ra.clamped, ra.velocity_scaled, ra.guard_acted, ra.held) == \
        (rb.clamped, rb.velocity_scaled, rb.guard_acted, rb.held)
    assert ra.errors.keys() == rb.errors.keys()
    assert np.allclose([ra.errors[k] for k in ra.errors], [rb.errors[k] for k in ra.errors], rtol=0, atol=1e-12,
                       equal_nan=True)
    if ra.min_distance_after is None:
        assert rb.min_distance_after is None
    else:
        assert rb.min_distance_after == pytest.approx(ra.min_distance_after, abs=GJK_TOL)
    return True


class Lockstep:
    """Steps the reference ``a`` and the compiled ``b``, ``b`` taking over ``a``'s state before
    every step, and counts the steps compared and those coal's witness choice excused."""

    def __init__(self, a: CCLIK, b: NativeCCLIK) -> None:
        self.a, self.b = a, b
        self.compared = self.excused = 0
        self.guard = self.clamped = self.scaled = 0

    def step(self, **kw):
        self.b.copy_state(self.a)
        ra, rb = self.a.step(dt=DT, **kw), self.b.step(dt=DT, **kw)
        if same_step(ra, rb):
            self.compared += 1
        else:
            self.excused += 1
        self.guard += ra.guard_acted
        self.clamped += ra.clamped > 0
        self.scaled += ra.velocity_scaled
        return ra

    def check(self, min_compared: int) -> None:
        assert self.compared >= min_compared
        assert self.excused <= 0.1 * (self.compared + self.excused)


@pytest.mark.parametrize("robot_name", ["talos", "g1", "icub", "romeo"])
def test_same_steps_as_the_reference_from_random_postures(robot_name):
    robot = build_model(load_profile(robot_name))
    rng = np.random.default_rng(7)
    run = Lockstep(CCLIK(robot), NativeCCLIK(robot))
    names = [d.name for d in robot.profile.descriptors]
    for trial in range(12):
        q0 = random_posture(robot, rng)
        run.a.reset(q0)
        p0 = run.a.positions()
        targets = {n: Target(p0[n] + rng.normal(0, 0.15, 3), rng.normal(0, 0.3, 3)) for n in names
                   if rng.random() < 0.8}
        kw: dict = {"targets": targets}
        if targets and trial % 3 == 1:  # speech: a nudge and a selection
            sel = next(iter(targets))
            kw.update(nudges={sel: rng.normal(0, 0.05, 3)}, selected=sel)
        if robot.profile.head_joints.joints and trial % 2 == 0:
            kw["head"] = {j: float(q0[robot.idx_q(j)] + 0.01) for j in robot.profile.head_joints.joints}
        for _ in range(8):  # (the first step after a reset scans cold in both: where coal's witness differs)
            run.step(**kw)
    run.check(min_compared=80)
    assert run.scaled > 0  # the draws did reach the velocity limit


def test_same_steps_when_the_guard_slides_and_shrinks(talos):
    """Crossing arms with the collision weights off: the guard acts on most steps."""
    gains = replace(talos.profile.gains, rho=1e-12)
    run = Lockstep(CCLIK(talos, gains), NativeCCLIK(talos, gains))
    p0 = run.a.positions()
    centre = 0.5 * (p0["left_wrist"] + p0["right_wrist"]) + np.array([0.3, 0.0, 0.2])
    targets = {"left_wrist": Target(centre + [0.0, -0.2, 0.0], np.zeros(3)),
               "right_wrist": Target(centre + [0.0, 0.2, 0.0], np.zeros(3))}
    for _ in range(200):
        run.step(targets=targets)
    run.check(min_compared=150)
    assert run.guard > 20


def test_same_steps_when_the_guard_is_driven_hard_at_the_velocity_limits(talos):
    """Arms swinging through each other with the collision weights off: the guard slides inside
    the velocity box on many steps, equally in both."""
    gains = replace(talos.profile.gains, rho=1e-12)
    run = Lockstep(CCLIK(talos, gains), NativeCCLIK(talos, gains))
    for k in range(300):
        run.step(targets=swinging_crossing_targets(run.a, k, DT))
    run.check(min_compared=250)
    assert run.guard > 50 and run.scaled > 50


def test_same_steps_at_the_joint_limits(talos):
    """A target out of reach drives arm joints into their limit band: their velocity boxes close at
    the band and the saturation holds them there (the other joints re-solved) on most steps."""
    run = Lockstep(CCLIK(talos), NativeCCLIK(talos))
    lo = talos.lower + talos.profile.position_margin
    hi = talos.upper - talos.profile.position_margin
    far = {"left_wrist": Target(run.a.positions()["left_elbow"] + [1.5, 0.0, 0.0], np.zeros(3))}
    at_band = 0
    for _ in range(300):
        r = run.step(targets=far)
        at_band += bool(np.any((r.q <= lo + 1e-9) | (r.q >= hi - 1e-9)))
    run.check(min_compared=250)
    assert at_band > 20 and run.scaled > 20


def test_same_steps_with_orientation_tasks_and_task_weights(talos):
    prof = talos.profile
    descs = tuple(replace(d, orientation=True, weight=2.0) if d.name == "left_wrist" else d for d in prof.descriptors)
    robot = replace(talos, profile=replace(prof, descriptors=descs))
    run = Lockstep(CCLIK(robot), NativeCCLIK(robot))
    p0 = run.a.positions()
    targets = {"left_wrist": Target(p0["left_wrist"] + [0.1, 0.05, 0.1], np.zeros(3)),
               "right_elbow": Target(p0["right_elbow"] + [0.0, -0.05, 0.0], np.zeros(3))}
    for _ in range(60):
        run.step(targets=targets)
    run.check(min_compared=55)


def test_same_steps_without_collision_checking(talos):
    prof = talos.profile
    robot = replace(talos, profile=replace(prof, collision=replace(prof.collision, enabled=False)))
    run = Lockstep(CCLIK(robot), NativeCCLIK(robot))
    targets = {"left_wrist": Target(run.a.positions()["left_wrist"] + [0.2, 0.0, 0.2], np.zeros(3))}
    for _ in range(20):
        assert len(run.step(targets=targets).near) == 0
    run.check(min_compared=20)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # the reference's numpy on Inf
def test_nonfinite_target_holds_in_both(talos):
    run = Lockstep(CCLIK(talos), NativeCCLIK(talos))
    bad = {"left_wrist": Target(np.array([np.inf, 0.0, 0.0]), np.zeros(3))}
    for _ in range(2):
        assert run.step(targets=bad).held
    run.check(min_compared=2)
    assert run.b.counters.nonfinite_holds == 2
    head = {j: float("nan") for j in talos.profile.head_joints.joints}
    q0 = run.a.q.copy()
    r = run.step(targets={}, head=head)
    assert r.held and np.array_equal(r.q, q0) and np.array_equal(run.b.q, q0)


@pytest.mark.skipif(not MOCAP.is_dir(), reason="needs ../shared/data/mocap (shared test data)")
def test_a_real_clip_retargets_equally_well(talos):
    """Free running (no state hand-over): the postures drift apart a little, the quality does not."""
    from kagami.perception.bvh import descriptor_track, load_bvh
    path = sorted(MOCAP.glob("**/*.bvh"))[0]
    track = descriptor_track(load_bvh(path), 200.0, anchor="follow")
    pts = track.points[:600]
    ra = retarget_track(talos, track.names, pts, 200.0, distance_every=25, backend="python")
    rb = retarget_track(talos, track.names, pts, 200.0, distance_every=25, backend="native")
    ma, mb = ra.metrics(), rb.metrics()
    assert np.abs(ra.q - rb.q).max() < 1e-2
    assert mb["hand_err_mm_p50"] == pytest.approx(ma["hand_err_mm_p50"], abs=0.2)
    assert mb["limit_violations"] == ma["limit_violations"] == 0
    margin = talos.profile.collision.safety_margin * 1e3
    assert mb["min_self_dist_mm"] >= margin - 1e-3 and ma["min_self_dist_mm"] >= margin - 1e-3


def test_bad_calls_are_refused_and_leave_the_state_alone(talos):
    s = NativeCCLIK(talos)
    step = s._native.step
    q0 = s.q.copy()
    one = np.array([0], dtype=np.int64)
    p, v, hv = np.zeros((1, 3)), np.zeros((1, 3)), np.ones(1, dtype=np.uint8)
    none_i, none_f = np.zeros(0, dtype=np.int64), np.zeros(0)
    with pytest.raises(ValueError, match="task index"):
        step(np.array([99], dtype=np.int64), p, v, hv, -1, none_i, none_f, DT)
    with pytest.raises(ValueError, match="tasks x 3"):
        step(one, np.zeros((2, 3)), v, hv, -1, none_i, none_f, DT)
    with pytest.raises(ValueError, match="dt"):
        step(one, p, v, hv, -1, none_i, none_f, 0.0)
    with pytest.raises(ValueError, match="head index"):
        step(one, p, v, hv, -1, np.array([999], dtype=np.int64), np.zeros(1), DT)
    with pytest.raises(ValueError, match="selected"):
        step(one, p, v, hv, 42, none_i, none_f, DT)
    with pytest.raises(TypeError):  # wrong dtype / dimensions never reach C++
        step(one, np.zeros(3), v, hv, -1, none_i, none_f, DT)
    with pytest.raises(ValueError, match="wrong size"):
        s._native.reset(np.zeros(3))
    # nothing moved: the next real step starts from q0
    r = s.step({}, DT)
    assert np.array_equal(r.q, q0)


def test_backend_choice():
    robot = build_model(load_profile("icub"))
    assert type(make_solver(robot, "python")) is CCLIK
    assert type(make_solver(robot, "native")) is NativeCCLIK
    assert make_solver(robot, "auto").backend == "native"
    with pytest.raises(ValueError, match="unknown CCLIK backend"):
        make_solver(robot, "fortran")


@pytest.mark.skipif(not MOCAP.is_dir(), reason="needs ../shared/data/mocap (shared test data)")
def test_same_steps_on_a_real_clip_through_the_pipeline(talos):
    """The service's pipeline (scaling, head, CCLIK) on a real clip, in lockstep."""
    from kagami.clip.track import task_frames
    from kagami.perception.bvh import descriptor_track, load_bvh
    from kagami.retarget.retargeter import Retargeter
    path = sorted(MOCAP.glob("**/*.bvh"))[-1]
    fps = 60.0 if path.parent.name == "cmu" else None
    track = descriptor_track(load_bvh(path, fps=fps), 200.0, anchor="follow")
    A, B = Retargeter(talos, backend="python"), Retargeter(talos, backend="native")
    compared = excused = 0
    for frame in task_frames(track.names, track.points[:500], 200.0):
        B.solver.copy_state(A.solver)
        ra, rb = A.process(frame), B.process(frame)
        if same_step(ra.result, rb.result):
            compared += 1
            assert np.allclose(ra.q, rb.q, rtol=0, atol=1e-9) and ra.held == rb.held
        else:
            excused += 1
    assert compared >= 450 and excused <= 25
    assert A.counters() == B.counters()


def test_without_the_compiled_step_auto_falls_back_loudly_and_native_refuses(monkeypatch, caplog):
    import kagami.retarget.native as native
    robot = build_model(load_profile("icub"))
    monkeypatch.setattr(native, "_cclik", None)
    monkeypatch.setattr(native, "NATIVE_ERROR", "ImportError: no module named _cclik")
    with caplog.at_level("WARNING", logger="kagami.retarget"):
        solver = make_solver(robot, "auto")
    assert type(solver) is CCLIK and solver.backend == "python"
    assert "not available (ImportError: no module named _cclik)" in caplog.text
    with pytest.raises(RuntimeError, match="not available: ImportError"):
        make_solver(robot, "native")
