"""The observer's timing under load, as pure properties: held torque steps at irregular state
stamps, gaps, every state between two ticks observed (however they are batched), and the contact
debounce by its definition."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.robot import default_params_path
from kagami.servo.core import STATE_BACKLOG, CoreConfig, ServoCore
from kagami.servo.observer import ContactDetector, MomentumObserver
from kagami.servo.transformer import UnitParams

K = 40.0


def _held_torque_run(stamps: np.ndarray, tau: np.ndarray, tau_ext: np.ndarray, inertia: np.ndarray):
    """Exact motion of decoupled rigid joints (Ĥ = diag(I), no Coriolis, no gravity) under a torque
    held over each interval (t_{k-1}, t_k] (what a position-controlled robot does with a command),
    plus an external torque; yields what a robot state reports: (t_k, q̇_k, τ_k)."""
    qd = np.zeros(len(inertia))
    yield stamps[0], qd.copy(), tau[0]
    for k in range(1, len(stamps)):
        qd = qd + (tau[k] + tau_ext[k]) / inertia * (stamps[k] - stamps[k - 1])
        yield stamps[k], qd.copy(), tau[k]


def _observe(samples, inertia: np.ndarray) -> np.ndarray:
    n = len(inertia)
    obs = MomentumObserver(n, K, max_gap_s=0.0225)
    H, C, g = np.diag(inertia), np.zeros((n, n)), np.zeros(n)
    return np.array([obs.update(t, H, C, g, qd, tau).copy() for t, qd, tau in samples])


def test_held_torque_steps_at_irregular_stamps_give_no_residual_and_a_push_gives_a_first_order_one():
    """Torque steps of up to ±60 N·m every state, states 2.5-7.5 ms apart (a loaded machine): the
    residual stays at rounding level without an external torque, and follows r = τ_ext (1 − e^{−K t})
    after one. The same samples read on a nominal 5 ms grid would give several N·m."""
    rng = np.random.default_rng(3)
    n_s = 300
    stamps = np.cumsum(rng.uniform(0.0025, 0.0075, n_s))
    inertia = np.array([0.05, 2.0])
    tau = rng.uniform(-60, 60, (n_s, 2))
    k_push = 200
    tau_ext = np.zeros((n_s, 2))
    tau_ext[k_push:] = [5.0, -12.0]
    r = _observe(_held_torque_run(stamps, tau, tau_ext, inertia), inertia)
    assert np.max(np.abs(r[:k_push])) < 1e-6
    t = stamps[k_push:] - stamps[k_push - 1]
    want = np.outer(1.0 - np.exp(-K * t), [5.0, -12.0])
    assert np.max(np.abs(r[k_push:] - want)) < 0.12 * 12.0  # discrete first order vs continuous
    assert np.all(np.abs(r[-20:] - [5.0, -12.0]) < 0.1)
    # the stamps matter: the same samples on a nominal grid are far off (this input tests something)
    nominal = [(k * 0.005, qd, tq) for k, (_, qd, tq) in enumerate(_held_torque_run(stamps, tau, tau_ext, inertia))]
    assert np.max(np.abs(_observe(nominal, inertia)[:k_push])) > 3.0


def test_gap_or_time_going_back_restarts_the_observer():
    obs = MomentumObserver(1, K, max_gap_s=0.0225)
    H, C, g = np.eye(1), np.zeros((1, 1)), np.zeros(1)
    obs.update(0.000, H, C, g, np.zeros(1), np.zeros(1))
    r = obs.update(0.005, H, C, g, np.array([1.0]), np.zeros(1))  # momentum from nowhere: 1/dt·... → contact-like
    assert abs(r[0]) > 1.0 and obs.resets == 0
    assert obs.update(0.030, H, C, g, np.array([5.0]), np.zeros(1))[0] == 0.0  # 25 ms gap: restart
    assert obs.resets == 1
    assert obs.update(0.020, H, C, g, np.array([5.0]), np.zeros(1))[0] == 0.0  # backwards: restart
    assert obs.resets == 2
    assert obs.update(0.025, H, C, g, np.array([5.0]), np.zeros(1))[0] == 0.0  # same momentum, no torque


# ---------------------------------------------------------------- debounce


def _debounce_reference(seq: list[float], on: float, off: float, n: int) -> list[bool]:
    """The definition: contact is raised at the n-th consecutive sample above ``on``, and stays until
    a sample below ``off``."""
    out, contact, run = [], False, 0
    for x in seq:
        run = run + 1 if x > on else 0
        if run >= n:
            contact = True
        elif x < off:
            contact = False
        out.append(contact)
    return out


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_contact_debounce_by_its_definition(n):
    rng = np.random.default_rng(n)
    d = ContactDetector(on=8.0, off=4.0, ticks_on=n)
    seq = list(rng.choice([1.0, 3.0, 6.0, 9.0, 20.0], 3000, p=[0.3, 0.1, 0.2, 0.3, 0.1]))
    got = [d.update(x) for x in seq]
    assert got == _debounce_reference(seq, 8.0, 4.0, n)
    assert any(got) and not all(got)
    # n − 1 samples above never raise it, however high; the n-th does (delay = n samples)
    d = ContactDetector(on=8.0, off=4.0, ticks_on=n)
    for _ in range(n - 1):
        assert not d.update(100.0)
    assert d.update(100.0)


# ---------------------------------------------------------------- every state observed by the core


@pytest.fixture
def make_core(talos):  # noqa: ANN001
    unit = UnitParams.load(default_params_path("talos"))

    def make() -> ServoCore:
        return ServoCore(talos.dynamics, unit, talos.limits(unit), CoreConfig(adaptive_lead=False, lead_s=0.0))
    return make


def _states(talos, n_states: int):  # noqa: ANN001
    """Robot states with torque steps (the servo's held commands) while the arm moves."""
    rng = np.random.default_rng(0)
    q0 = talos.q_reference
    g = talos.dynamics.gravity(q0)
    out = []
    for k in range(n_states):
        qd = 0.2 * np.sin(0.05 * k + np.arange(len(q0)))
        tau = g + rng.uniform(-10, 10, len(q0))
        out.append((q0 + 0.001 * k * qd, qd, tau, (k + 1) * 5_000_000))
    return out


def _feed(core: ServoCore, talos, states, batch: int) -> list[float]:  # noqa: ANN001
    """Deliver the states ``batch`` at a time between ticks; returns the residual after each tick."""
    names = list(talos.names)
    res = []
    for i in range(0, len(states), batch):
        for q, qd, tau, stamp in states[i:i + batch]:
            core.on_state(names, q.tolist(), qd.tolist(), tau.tolist(), stamp_ns=stamp, recv_ns=stamp + 1)
        core.tick(states[min(i + batch, len(states)) - 1][3] + 2)
        res.append(core.observer.r.copy())
    return res


def test_states_between_ticks_are_all_observed_however_they_are_batched(make_core, talos):
    """A loaded servo misses ticks while the robot keeps publishing: the residual must be the one of
    every state, not of the newest per tick."""
    states = _states(talos, 60)
    one = _feed(make_core(), talos, states, 1)
    four = _feed(make_core(), talos, states, 4)
    np.testing.assert_allclose(four[-1], one[-1], atol=1e-9)
    assert np.max(np.abs(one[-1])) > 0.1  # the states do excite the residual


def test_backlog_overflow_is_counted_and_restarts_the_observer(make_core, talos):
    core = make_core()
    states = _states(talos, STATE_BACKLOG + 10)
    _feed(core, talos, states[:2], 1)
    assert core.observer.resets == 0
    _feed(core, talos, states[2:], len(states) - 2)
    c = core.counters()
    assert c["observer_states_dropped"] == len(states) - 2 - STATE_BACKLOG
    assert c["observer_resets"] >= 1


# ---------------------------------------------------------------- reference acceleration spikes


def _tracking_tau(talos, qdd_last: np.ndarray, acc_max: float) -> tuple[np.ndarray, ServoCore]:  # noqa: ANN001
    """Torque of a tracking core at rest on the reference, whose last reference carries ``qdd_last``."""
    unit = UnitParams.load(default_params_path("talos"))
    core = ServoCore(talos.dynamics, unit, talos.limits(unit),
                     CoreConfig(adaptive_lead=False, lead_s=0.0, blend_s=0.001, ref_acc_max=acc_max))
    names, q0, z = list(talos.names), talos.q_reference, [0.0] * len(talos.names)
    res = None
    for k in range(1, 12):
        p = k * 5_000_000
        core.on_state(names, q0.tolist(), z, z, stamp_ns=p + 1, recv_ns=p + 2)
        qdd = qdd_last if k >= 9 else np.zeros(len(q0))  # FIFO depth 2: popped two ticks later
        core.on_reference(names, q0.tolist(), z, qdd.tolist(), source="r", seq=k, stamp_ns=p, recv_ns=p)
        res = core.tick(p + 3)
    assert core.mode.mode == "tracking"
    return res.tau, core


def test_reference_acceleration_spike_is_bounded_in_the_torque(talos):
    """A one-tick q̈_r spike (retargeting's second difference under load) moves the torque by at most
    Ĥ·acc_max, not Ĥ·spike; 0 disables the bound."""
    j = list(talos.names).index("arm_right_2_joint")
    spike = np.zeros(len(talos.names))
    spike[j] = 500.0
    base, _ = _tracking_tau(talos, np.zeros(len(spike)), 5.0)
    bounded, core = _tracking_tau(talos, spike, 5.0)
    unbounded, _ = _tracking_tau(talos, spike, 0.0)
    H = talos.dynamics.terms(talos.q_reference, np.zeros(len(spike))).H
    np.testing.assert_allclose(bounded - base, H[:, j] * 5.0, atol=1e-6)
    # unbounded, the spike's torque runs into the joint's saturation (22 N·m on the shoulder)
    assert np.max(np.abs(unbounded - base)) > 2.0 * np.max(np.abs(bounded - base))
    assert core.counters()["ref_acc_bounded"] >= 1


def test_observer_integrates_over_the_robots_sample_times_not_the_publish_stamps(make_core, talos):
    """A robot (or sim) preempted between measuring and publishing stamps its states late: with
    ``sample_ns`` the residual is the one of the true intervals, whatever the stamps."""
    names = list(talos.names)
    states = _states(talos, 60)
    rng = np.random.default_rng(5)

    def run(jitter_ns: np.ndarray, with_sample: bool) -> np.ndarray:
        core = make_core()
        for (q, qd, tau, t), j in zip(states, jitter_ns):
            core.on_state(names, q.tolist(), qd.tolist(), tau.tolist(), stamp_ns=t + int(j), recv_ns=t + int(j) + 1,
                          sample_ns=t if with_sample else None)
            core.tick(t + int(j) + 2)
        return core.observer.r.copy()

    jitter = np.cumsum(rng.uniform(0, 4e6, len(states)))  # 0-4 ms later each time, increasing
    jitter = np.minimum(jitter, np.arange(len(states)) * 4e6)
    exact = run(np.zeros(len(states)), True)
    np.testing.assert_allclose(run(jitter, True), exact, atol=1e-9)
    assert np.max(np.abs(run(jitter, False) - exact)) > 0.05  # the stamps alone would be off


# ---------------------------------------------------------------- late and stale robot states


def test_late_state_holds_posture_keeps_mode_and_a_dead_robot_halts(talos):
    unit = UnitParams.load(default_params_path("talos"))
    cfg = CoreConfig(adaptive_lead=False, lead_s=0.0, blend_s=0.001)
    core = ServoCore(talos.dynamics, unit, talos.limits(unit), cfg)
    names, q0, z = list(talos.names), talos.q_reference, [0.0] * len(talos.names)
    P = 5_000_000

    def tick(k: int, state: bool = True):  # noqa: ANN202
        if state:
            core.on_state(names, (q0 + 0.001 * k).tolist(), z, z, stamp_ns=k * P + 1, recv_ns=k * P + 2)
        core.on_reference(names, q0.tolist(), z, z, source="r", seq=k, stamp_ns=k * P, recv_ns=k * P)
        return core.tick(k * P + 3)

    for k in range(1, 8):
        res = tick(k)
    assert core.mode.mode == "tracking" and res.tau is not None
    k = 8
    while (k - 7) * P + 1 <= cfg.state_hold_s * 1e9:  # states stop (age (k − 7) P + 1 ns): not late yet
        last = tick(k, state=False)
        assert last.tau is not None
        k += 1
    held = tick(k, state=False)  # late: the robot holds the position last commanded (no step), mode kept
    assert held.tau is None and core.mode.mode == "tracking"
    np.testing.assert_allclose(held.position, last.position)
    np.testing.assert_allclose(held.velocity, 0.0)
    assert core.counters()["state_late_holds"] == 1
    res = tick(k + 1)  # states back: tracking torque again
    assert res.tau is not None and core.mode.mode == "tracking"
    # a dead robot: position hold, then halted once the state is older than the timeout
    k0 = k + 1
    k = k0 + 1
    torques = []
    while core.mode.mode == "tracking":
        torques.append(tick(k, state=False).tau is not None)
        k += 1
    assert core.mode.reason == "robot state stale"
    assert sum(torques) == round(cfg.state_hold_s / 0.005) - 1  # torque only while the state is younger
    assert (k - 1 - k0) * P / 1e9 == pytest.approx(cfg.state_timeout_s, abs=0.006)
    assert core.counters()["state_late_holds"] == 2


# ---------------------------------------------------------------- joints against their stops


def test_a_joint_against_its_stop_is_left_out_of_detection_the_others_are_not(make_core, talos):
    """The stop's reaction is an external torque on that joint only; a push elsewhere still counts."""
    from kagami.servo.core import STOP_TOLERANCE
    from kagami.servo.safety import at_mechanical_stop

    lo, hi = talos.dynamics.q_min, talos.dynamics.q_max
    q = 0.5 * (lo + hi)
    j = list(talos.names).index("torso_2_joint")
    for v, want in ((lo[j] - 0.001, True), (lo[j] + 0.9 * STOP_TOLERANCE, True), (lo[j] + 0.02, False),
                    (hi[j], True)):
        q2 = q.copy()
        q2[j] = v
        assert at_mechanical_stop(q2, lo, hi, STOP_TOLERANCE)[j] == want
        assert not np.delete(at_mechanical_stop(q2, lo, hi, STOP_TOLERANCE), j).any()

    # the same momentum jump, on a joint against its stop and away from it
    names = list(talos.names)
    def residual(qj: float) -> tuple[float, str, int]:
        core = make_core()
        q0 = talos.q_reference.copy()
        q0[j] = qj
        g = talos.dynamics.gravity(q0)
        for k in range(1, 4):
            qd = np.zeros(len(q0))
            if k == 3:
                qd[j] = 0.5  # a stop or a push gave torso_2 momentum the torque does not explain
            core.on_state(names, q0.tolist(), qd.tolist(), g.tolist(), stamp_ns=k * 5_000_000, recv_ns=k * 5_000_000)
            core.tick(k * 5_000_000 + 1)
        return core.residual, core.residual_joint, core.counters()["stop_masked"]
    free = residual(lo[j] + 0.05)
    stop = residual(lo[j] - 0.001)
    assert free[1] == "torso_2_joint" and free[2] == 0
    assert stop[1] != "torso_2_joint" and stop[0] < 0.5 * free[0] and stop[2] > 0


# ---------------------------------------------------------------- torque over a held interval


def test_interval_mean_torque_from_the_unit_model():
    """A joint moving through held-command intervals of a stiff unit (the identified torso pitch
    unit): the unit model's mean over each interval is close to the true mean, the end sample is
    biased by about k_p·q̇·P/2 (several N·m at 1 rad/s)."""
    from kagami.servo.transformer import interval_mean_torque, unit_torque

    unit = UnitParams.load(default_params_path("talos")).select(["torso_2_joint"])
    inertia, sub, P = 6.0, 100, 0.005
    q, qd = np.zeros(1), np.array([-1.0])
    rng = np.random.default_rng(2)
    err_model, err_end = [], []
    for _ in range(40):
        q_c = q + qd * P + rng.uniform(-0.004, 0.004, 1)  # a command held for one interval
        qd_c = qd.copy()
        q0, qd0, taus = q.copy(), qd.copy(), []
        for _ in range(sub):  # the joint under the unit, fine steps
            tau = unit_torque(unit, q_c, qd_c, q, qd)
            taus.append(tau)
            qd = qd + tau / inertia * (P / sub)
            q = q + qd * (P / sub)
        tau_end = unit_torque(unit, q_c, qd_c, q, qd)
        true = np.mean(taus, axis=0)
        err_model.append(float(abs(interval_mean_torque(unit, tau_end, q, q0, qd, qd0) - true)[0]))
        err_end.append(float(abs(tau_end - true)[0]))
    print(f"\nINTERVAL mean |error| end sample {np.mean(err_end):.2f} N·m, unit model {np.mean(err_model):.3f} N·m")
    assert np.mean(err_end) > 2.0  # the end sample alone: biased by N·m
    assert np.mean(err_model) < 0.2 * np.mean(err_end)


def test_the_resume_blend_pauses_while_late_states_hold_the_robot(talos):
    """A sim stall during the resume blend: the robot is held at the last state's posture, so when
    states return the blend goes on from where it was (no step by the stalled time)."""
    unit = UnitParams.load(default_params_path("talos"))
    cfg = CoreConfig(adaptive_lead=False, lead_s=0.0, blend_s=1.0, auto_start=True)
    core = ServoCore(talos.dynamics, unit, talos.limits(unit), cfg)
    names, q0, z = list(talos.names), talos.q_reference, [0.0] * len(talos.names)
    P = 5_000_000

    def tick(k: int, state: bool = True):  # noqa: ANN202
        if state:
            core.on_state(names, q0.tolist(), z, z, stamp_ns=k * P + 1, recv_ns=k * P + 2)
        core.on_reference(names, (q0 + 0.3).tolist(), z, z, source="r", seq=k, stamp_ns=k * P, recv_ns=k * P)
        return core.tick(k * P + 3)

    k = 1
    while core.mode.mode != "tracking":
        tick(k)
        k += 1
    for _ in range(40):  # 0.2 s of the blend
        tick(k)
        k += 1
    before = core.blend_progress(k * P + 3)
    assert 0.15 < before < 0.25
    stall = 60  # 0.3 s without states: late-state holds
    for _ in range(stall):
        assert tick(k, state=False).tau is None or core.mode.mode == "tracking"
        k += 1
    assert core.counters()["state_late_holds"] >= 1
    tick(k)  # states are back
    after = core.blend_progress(k * P + 3)
    # progressed by the ticks before the robot was held (state_hold_s), not by the stall
    assert after - before == pytest.approx(cfg.state_hold_s / cfg.blend_s, abs=0.012)  # unpaused: +0.35
