"""Pure parts of the servo: FIFO, modes, blend, gains, safety, transformer inverse, identification fit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kagami.servo import modes
from kagami.servo.blend import Blend, min_jerk
from kagami.servo.control import Gains, computed_torque, resolved_acceleration
from kagami.servo.fifo import JitterFifo
from kagami.servo.identify import excitation, fit_unit
from kagami.servo.observer import ContactDetector
from kagami.servo.safety import Limits, all_finite, clamp_reference, saturate_torque
from kagami.servo.transformer import UnitParams, transform, unit_torque


# ---------------------------------------------------------------- FIFO (Section II-B)

def _push(f: JitterFifo, i: int, t: int, src: str = "r") -> bool:
    return f.push(i, source=src, seq=i, stamp_ns=1000 + i, arrival_ns=t)


def test_fifo_absorbs_arrival_jitter_and_keeps_order():
    rng = np.random.default_rng(1)
    f: JitterFifo[int] = JitterFifo(depth=2, capacity=8)
    period = 5_000_000
    # arrivals at k*period + jitter up to 0.9 period; pops at k*period + period/2 after 2 ticks of priming
    arrivals = [(k * period + int(rng.uniform(0, 0.9) * period), k) for k in range(400)]
    out, ai = [], 0
    for tick in range(398):
        now = tick * period + period // 2 + period
        while ai < len(arrivals) and arrivals[ai][0] <= now:
            _push(f, arrivals[ai][1], arrivals[ai][0])
            ai += 1
        out.append(f.pop())
    released = [x for x in out if x is not None]
    assert released == list(range(len(released))) and len(released) >= 390  # exactly one per tick, in order, none repeated
    assert f.counters.underruns == 0


def test_fifo_burst_adds_no_lasting_latency():
    """One entry in and one out per tick: after a burst the level must come back to ``depth``,
    otherwise every later reference waits the burst's length (latency grows to ``capacity``)."""
    f: JitterFifo[int] = JitterFifo(depth=2, capacity=8)
    seq = 0
    for _ in range(6):  # a burst of 6 at once
        _push(f, seq, seq)
        seq += 1
    for tick in range(20):  # then steady: one arrival per tick
        _push(f, seq, seq)
        seq += 1
        released = f.pop()
        assert len(f) <= f.depth
    assert released == seq - 1 - f.depth  # the newest released trails the newest pushed by depth ticks
    assert f.counters.drained == 4  # 7 queued at the first release: 1 released, 4 skipped, depth 2 kept
    assert f.counters.underruns == 0


def test_fifo_underrun_repeats_last_and_reprimes():
    f: JitterFifo[int] = JitterFifo(depth=2, capacity=8)
    assert f.pop() is None
    _push(f, 0, 0)
    assert f.pop() is None  # not primed yet
    _push(f, 1, 1)
    assert f.pop() == 0 and f.pop() == 1
    assert f.pop() == 1 and f.counters.underruns == 1  # dry: repeat last
    _push(f, 2, 2)
    assert f.pop() == 1  # re-priming to depth 2
    _push(f, 3, 3)
    assert f.pop() == 2


def test_fifo_overflow_drops_oldest_and_rejects_out_of_order():
    f: JitterFifo[int] = JitterFifo(depth=1, capacity=3)
    for i in range(6):
        _push(f, i, i)
    assert f.counters.overflows == 3 and len(f) == 3
    assert f.pop() == 3
    assert not f.push(99, source="r", seq=4, stamp_ns=1000 + 4, arrival_ns=9)  # repeated seq and stamp
    assert f.counters.out_of_order == 1
    assert f.push(0, source="r", seq=0, stamp_ns=10**9, arrival_ns=10)  # restarted publisher: newer stamp
    with pytest.raises(ValueError):
        JitterFifo(depth=4, capacity=2)


# ---------------------------------------------------------------- modes

def _inp(**kw) -> modes.ModeInputs:
    base = dict(ref_fresh=True, contact=False, contact_clear=True, state_fresh=True, fault=None)
    base.update(kw)
    return modes.ModeInputs(**base)


def test_modes_start_contact_float_resume():
    s = modes.ModeState()
    s = modes.step(s, _inp(ref_fresh=False), None, 1)
    assert s.mode == "halted"
    s = modes.step(s, _inp(), None, 2)
    assert s.mode == "tracking" and not s.auto_start
    s = modes.step(s, _inp(contact=True, contact_clear=False), None, 3)
    assert s.mode == "floating" and s.reason == "contact detected"
    s = modes.step(s, _inp(contact=False, contact_clear=True), None, 4)
    assert s.mode == "floating"  # never leaves floating by itself
    r = modes.step(s, _inp(contact=True, contact_clear=False), "resume", 5)
    assert r.mode == "floating" and "contact still present" in r.reason
    r = modes.step(s, _inp(ref_fresh=False), "resume", 5)
    assert r.mode == "floating" and "no fresh reference" in r.reason
    s = modes.step(s, _inp(), "resume", 6)
    assert s.mode == "tracking" and s.since_ns == 6


def test_modes_stale_reference_halts_and_needs_resume():
    s = modes.step(modes.ModeState(), _inp(), None, 1)
    s = modes.step(s, _inp(ref_fresh=False), None, 2)
    assert (s.mode, s.reason) == ("halted", "reference stale")
    s = modes.step(s, _inp(), None, 3)
    assert s.mode == "halted"  # fresh references alone do not restart after the first start
    s = modes.step(s, _inp(), "resume", 4)
    assert s.mode == "tracking"
    s = modes.step(s, _inp(), "stop", 5)
    assert (s.mode, s.reason) == ("halted", "stop command")


def test_estop_latches_until_reset():
    s = modes.step(modes.ModeState(), _inp(), None, 1)
    s = modes.step(s, _inp(), "estop", 2)
    assert s.mode == "estop"
    for cmd in (None, "resume", "stop"):
        assert modes.step(s, _inp(), cmd, 3).mode == "estop"
    s = modes.step(s, _inp(), "reset", 4)
    assert s.mode == "halted"
    assert modes.step(s, _inp(), None, 5).mode == "halted"  # reset does not resume
    assert modes.step(s, _inp(), "resume", 6).mode == "tracking"


def test_faults_halt_from_any_mode_but_estop():
    for start in ("tracking", "floating", "halted"):
        s = modes.ModeState(mode=start, reason="x", auto_start=False)
        assert modes.step(s, _inp(fault="nan"), None, 1).mode == "halted"
        assert modes.step(s, _inp(state_fresh=False), None, 1).reason == "robot state stale"
    e = modes.ModeState(mode="estop", reason="e-stop")
    assert modes.step(e, _inp(fault="nan"), None, 1).mode == "estop"


def test_contact_hysteresis():
    d = ContactDetector(on=6.0, off=3.0, ticks_on=2)
    assert not d.update(7.0)  # one tick above is not enough
    assert d.update(7.0)
    assert d.update(4.0)  # between release and threshold: stays
    assert not d.update(2.9)
    assert not d.update(7.0) and d.update(6.5)
    with pytest.raises(ValueError):
        ContactDetector(on=3.0, off=3.0)


# ---------------------------------------------------------------- blend

def test_min_jerk_boundary_conditions_and_derivatives():
    assert min_jerk(0.0) == (0.0, 0.0, 0.0) and min_jerk(1.0) == (1.0, 0.0, 0.0)
    h = 1e-6
    for u in (0.1, 0.37, 0.5, 0.8):
        s, ds, dds = min_jerk(u)
        assert ds == pytest.approx((min_jerk(u + h)[0] - min_jerk(u - h)[0]) / (2 * h), rel=1e-5)
        assert dds == pytest.approx((min_jerk(u + h)[1] - min_jerk(u - h)[1]) / (2 * h), rel=1e-4, abs=1e-6)


def test_blend_starts_at_posture_and_is_differentiable():
    q0 = np.array([0.3, -0.2])
    b = Blend(q0, t0_ns=0, duration_s=1.0)

    def ref(t):
        return np.array([np.sin(t), np.cos(2 * t)]), np.array([np.cos(t), -2 * np.sin(2 * t)]), \
            np.array([-np.sin(t), -4 * np.cos(2 * t)])
    q, qd, qdd = b.apply(0, *ref(0.0))
    np.testing.assert_allclose(q, q0)  # no jump
    h = 1e-5
    for t in (0.2, 0.5, 0.9):
        q, qd, qdd = b.apply(int(t * 1e9), *ref(t))
        qp = b.apply(int((t + h) * 1e9), *ref(t + h))
        qm = b.apply(int((t - h) * 1e9), *ref(t - h))
        np.testing.assert_allclose(qd, (qp[0] - qm[0]) / (2 * h), atol=1e-4)
        np.testing.assert_allclose(qdd, (qp[1] - qm[1]) / (2 * h), atol=1e-3)
    q, qd, qdd = b.apply(int(1.5e9), *ref(1.5))
    np.testing.assert_allclose(q, ref(1.5)[0])
    assert b.done(int(1.0e9))


# ---------------------------------------------------------------- control law

def test_kv_is_critical_damping():
    for kp in (1.0, 100.0, 400.0):
        g = Gains.critical(kp)
        assert g.kv == pytest.approx(2 * math.sqrt(kp))
        poles = np.roots([1.0, g.kv, g.kp])  # ë + kv ė + kp e = 0
        np.testing.assert_allclose(poles, [-math.sqrt(kp)] * 2, rtol=1e-6)
    with pytest.raises(ValueError):
        Gains.critical(0.0)
    with pytest.raises(ValueError):
        Gains.critical(float("nan"))


def test_resolved_acceleration_and_computed_torque_are_eqs_20_22():
    g = Gains.critical(25.0)
    qr, qdr, qddr = np.array([1.0, 2.0]), np.array([0.5, 0.0]), np.array([0.1, -0.2])
    q, qd = np.array([0.8, 2.1]), np.array([0.4, 0.3])
    a = resolved_acceleration(g, qr, qdr, qddr, q, qd)
    np.testing.assert_allclose(a, qddr + 10.0 * (qdr - qd) + 25.0 * (qr - q))
    H = np.array([[2.0, 0.3], [0.3, 1.0]])
    np.testing.assert_allclose(computed_torque(H, np.array([0.1, 0.2]), np.array([5.0, 1.0]), a),
                               H @ a + [5.1, 1.2])


# ---------------------------------------------------------------- safety

def _limits() -> Limits:
    return Limits(q_min=np.array([-1.0, -1.0]), q_max=np.array([1.0, 1.0]), qd_max=np.array([2.0, 2.0]),
                  tau_max=np.array([10.0, 5.0]))


def test_clamp_reference_and_saturation():
    q, qd, n = clamp_reference(_limits(), np.array([1.5, 0.2]), np.array([0.5, -3.0]))
    np.testing.assert_allclose(q, [1.0, 0.2])
    np.testing.assert_allclose(qd, [0.0, -2.0])  # outward velocity at the limit zeroed
    assert n == 2
    tau, k = saturate_torque(_limits(), np.array([-20.0, 4.0]))
    np.testing.assert_allclose(tau, [-10.0, 4.0]) and k == 1
    assert all_finite(np.ones(2), None) and not all_finite(np.array([1.0, np.nan]))
    with pytest.raises(ValueError):
        Limits(np.array([1.0]), np.array([0.0]), np.array([1.0]), np.array([1.0]))


# ---------------------------------------------------------------- transformer and identification

def _unit(kf_equals_kd: bool = True) -> UnitParams:
    kd = np.array([12.0, 10.0, 60.0])
    return UnitParams(("a", "b", "c"), kp=np.array([400.0, 300.0, 2000.0]), kd=kd,
                      kf=kd.copy() if kf_equals_kd else np.zeros(3), bias=np.array([0.0, 0.1, -0.2]),
                      tau_max=np.array([45.0, 45.0, 78.0]), fit_rms=np.zeros(3))


@pytest.mark.parametrize("strategy,kf", [("velocity", True), ("position", True), ("position", False)])
def test_transformer_inverts_the_unit(strategy, kf):
    p = _unit(kf)
    rng = np.random.default_rng(0)
    for _ in range(50):
        tau_d = rng.uniform(-40, 40, 3)
        q, qd = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)
        pos, vel = transform(p, tau_d, q, qd, strategy=strategy)
        np.testing.assert_allclose(unit_torque(p, pos, vel, q, qd), tau_d, atol=1e-9)
    if not kf:
        with pytest.raises(ValueError):
            transform(p, tau_d, q, qd, strategy="velocity")


def test_transformer_predicts_the_hold_interval():
    p = _unit()
    pos, _ = transform(p, np.zeros(3), np.zeros(3), np.ones(3), strategy="velocity", age_s=0.001, lead_s=0.002)
    np.testing.assert_allclose(pos, [0.003] * 3)
    rng = np.random.default_rng(2)
    tau_d, q, qd, qdd = rng.uniform(-20, 20, 3), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-9, 9, 3)
    h = 0.0025
    pos, vel = transform(p, tau_d, q, qd, strategy="position", lead_s=h, qdd=qdd)
    q_h, v_h = q + qd * h + 0.5 * qdd * h * h, qd + qdd * h
    np.testing.assert_allclose(unit_torque(p, pos, vel, q_h, v_h), tau_d, atol=1e-9)  # τ_d at the predicted state


def test_unit_params_file_roundtrip(tmp_path):
    p = _unit()
    p = UnitParams(p.names, p.kp, p.kd, p.kf, p.bias, np.array([45.0, np.inf, 78.0]), p.fit_rms, {"robot": "x"})
    p.save(tmp_path / "u.json")
    back = UnitParams.load(tmp_path / "u.json")
    np.testing.assert_allclose(back.kp, p.kp) and np.testing.assert_allclose(back.tau_max, p.tau_max)
    assert back.select(["c", "a"]).names == ("c", "a")
    with pytest.raises(KeyError, match="lack joints: z"):
        back.select(["z"])
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError):
        UnitParams.load(tmp_path / "bad.json")


def test_fit_recovers_unit_parameters_from_simulated_joints():
    """Fit on data from an independently integrated joint (inertia + gravity-like load + noise)."""
    p = _unit()
    n, rate, sub = 3, 200.0, 10
    ex = excitation(np.zeros(n), -np.ones(n), np.ones(n), amplitude=0.1, velocity=0.5, hold_s=0.06,
                    duration_s=6.0, rate_hz=rate, seed=3)
    inertia = np.array([0.4, 0.02, 2.0])
    rng = np.random.default_rng(5)
    q, qd = np.zeros(n), np.zeros(n)
    rows = []
    dt = 1.0 / (rate * sub)
    for k in range(len(ex.q_c)):
        for _ in range(sub):  # 2 kHz integration of the joint under the unit
            tau = unit_torque(p, ex.q_c[k], ex.qd_c[k], q, qd)
            qd = qd + dt * (tau - 3.0 * np.sin(q)) / inertia
            q = q + dt * qd
        tau = unit_torque(p, ex.q_c[k], ex.qd_c[k], q, qd)  # what the unit delivers at the sampled state
        rows.append((ex.q_c[k], ex.qd_c[k], q.copy(), qd.copy(), tau + rng.normal(0, 0.05, n)))
    qc, qdc, qs, qds, taus = (np.array(x) for x in zip(*rows))
    fit = fit_unit(list(p.names), qc, qdc, qs, qds, taus)
    np.testing.assert_allclose(fit.kp, p.kp, rtol=0.02)
    np.testing.assert_allclose(fit.kd, p.kd, rtol=0.05)
    np.testing.assert_allclose(fit.kf, p.kf, rtol=0.05)
    assert fit.takes_velocity() and fit.default_strategy() == "position"
    assert fit.tau_max[2] == pytest.approx(78.0, rel=0.01)  # joint c saturates (kp * 0.1 rad > 78 N·m)


def test_shipped_unit_parameters_match_the_profile_they_were_identified_on():
    """params/talos.json was identified on the sim, whose units come from the profile's [actuators]:
    a profile change that is not followed by `kagami servo identify` fails here (the transformer
    would otherwise invert the wrong units)."""
    from kagami.robot import default_params_path, load_profile
    from kagami.servo.transformer import UnitParams

    profile = load_profile("talos")
    params = UnitParams.load(default_params_path("talos"))
    assert set(params.names) == set(profile.reference_joints), "servo joints differ: re-run `kagami servo identify`"
    for i, name in enumerate(params.names):
        act = profile.actuators[name]
        assert abs(params.kp[i] / act.kp_position - 1) < 0.05, (name, params.kp[i], act.kp_position)
        assert abs(params.kd[i] / act.kv_velocity - 1) < 0.05, (name, params.kd[i], act.kv_velocity)
        if np.isfinite(params.tau_max[i]):  # inf: the excitation never saturated this unit (identify.py)
            assert params.tau_max[i] == pytest.approx(act.torque_limit, rel=0.02), name
