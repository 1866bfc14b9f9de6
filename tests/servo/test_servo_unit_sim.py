"""The position control unit of the real sim process, seen from outside: `kagami servo identify`
recovers its parameters, and the transformer with identified parameters makes the joints deliver
the commanded torque (gravity compensation holds the arm; a torque step gives the predicted
acceleration)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from kagami.protocol import JointCommand, JointState
from kagami.robot import default_params_path
from kagami.servo.cli import StateInbox, main as servo_cli
from kagami.servo.timing import TickGrid
from kagami.servo.transformer import UnitParams, transform

from .conftest import state_q  # noqa: TID252


def test_identify_recovers_sim_units(bus, start_service, talos, tmp_path, capsys):
    start_service("sim")
    out = tmp_path / "unit.json"
    rc = servo_cli(["identify", *bus.client_args(), "--out", str(out), "--duration", "6", "--compare-profile"])
    text = capsys.readouterr()
    assert rc == 0, text.err
    fit = UnitParams.load(out)
    assert fit.names == talos.names
    true = [talos.profile.actuators[n] for n in fit.names]
    kp = np.array([a.kp_position for a in true])
    kv = np.array([a.kv_velocity for a in true])
    np.testing.assert_allclose(fit.kp, kp, rtol=0.06)
    np.testing.assert_allclose(fit.kd, kv, rtol=0.06)
    np.testing.assert_allclose(fit.kf, kv, rtol=0.06)  # the units take velocity feed-forward
    limit = np.array([a.torque_limit for a in true])
    seen = np.isfinite(fit.tau_max)
    assert seen.any(), "the excitation saturated no unit"
    np.testing.assert_allclose(fit.tau_max[seen], limit[seen], rtol=0.02)
    assert "IDENTIFY kp_err_pct_max=" in text.out


def test_identify_without_robot_fails_clearly(bus, capsys):
    rc = servo_cli(["identify", *bus.client_args(), "--wait", "1"])
    assert rc == 1
    assert "no robot state" in capsys.readouterr().err
    assert servo_cli([]) == 2
    with pytest.raises(SystemExit) as exc:
        servo_cli(["identify", "--help"])
    assert exc.value.code == 0


def _drive(bus, talos, unit, seconds, torque_of, keep_tau=False):  # noqa: ANN001
    """Play a torque servo from the test: per received state, τ = torque_of(t, q, qd) -> transformer."""
    names = list(talos.names)
    dyn = talos.dynamics
    inbox = StateInbox()
    bus.node.subscribe("robot/state", JointState, inbox.add)
    pub = bus.publisher("robot/command", JointCommand)
    assert pub.wait_matched(10)
    log = []
    t0 = None
    grid = TickGrid(0.005, 0.005, unit_delay_s=0.001)
    while True:
        got = inbox.next(2.0)
        assert got is not None, "sim state stopped"
        batch = [got, *inbox.drain()]
        msg = batch[-1][0]
        q, qd = state_q(msg, names), np.array([msg.qd[msg.names.index(n)] for n in names])
        t = msg.header.stamp_ns / 1e9
        t0 = t if t0 is None else t0
        if t - t0 > seconds:
            return log
        tau = torque_of(t - t0, q, qd)
        for m, recv in batch:
            grid.observe(m.header.stamp_ns, recv)
        # horizon from the sim's tick grid: P/2 when answered before its next tick (kagami.servo.timing)
        lead = grid.horizon_s(msg.header.stamp_ns, time.monotonic_ns())
        pos, vel = transform(unit, tau, q, qd, strategy="position", lead_s=lead, qdd=dyn.forward(q, qd, tau))
        pub.put(JointCommand(header=pub.header(), names=names, position=pos.tolist(), velocity=vel.tolist()))
        log.append((t - t0, q, qd, np.array([msg.tau[msg.names.index(n)] for n in names])) if keep_tau
                   else (t - t0, q, qd))


def test_gravity_compensated_arm_stays_put(bus, start_service, talos):
    """The sim with its physical joints (URDF friction and damping): τ = τ̂_g through the transformer
    holds the arm; the same loop with zero torque lets it fall (the test can fail)."""
    start_service("sim")
    unit = UnitParams.load(default_params_path("talos")).select(talos.names)
    dyn = talos.dynamics
    names = list(talos.names)
    arm = [names.index(f"arm_left_{k}_joint") for k in (1, 2, 3, 4)] + [names.index("torso_2_joint")]
    log = _drive(bus, talos, unit, 1.5, lambda t, q, qd: dyn.gravity(q))
    drift_g = float(np.max(np.abs(log[-1][1] - log[5][1])[arm]))
    log0 = _drive(bus, talos, unit, 0.4, lambda t, q, qd: np.zeros_like(q))
    drift_0 = float(np.max(np.abs(log0[-1][1] - log0[0][1])[arm]))
    print(f"\nGRAVITY drift_rad_comp_1.5s={drift_g:.4f} drift_rad_zero_torque_0.4s={drift_0:.3f}")
    assert drift_g < 0.02, f"gravity-compensated arm drifted {drift_g:.3f} rad"
    assert drift_0 > 5 * drift_g


def test_torque_step_gives_predicted_acceleration(talos):
    """The sim's own physics and units (``kagami.sim.physics.Simulator`` on the sim's MuJoCo model,
    without passive losses), driven tick-synchronously at 200 Hz with 5 physics steps per command as
    the sim service does, but in-process so a loaded test machine cannot disturb the timing.
    Under gravity compensation a torque step Δτ on one joint accelerates it as Eq. 19 predicts
    when every unit delivers the commanded torque: q̈ = Ĥ⁻¹ Δτ (the others float)."""
    from kagami.sim.model import build_model as build_sim_model
    from kagami.sim.physics import Simulator

    sm = build_sim_model(talos.profile, passive=False, self_collision=False)
    sim = Simulator(sm)
    unit = UnitParams.load(default_params_path("talos")).select(talos.names)
    dyn = talos.dynamics
    names = list(talos.names)
    ix = np.array([sm.index(n) for n in names])
    hold = talos.q_reference
    targets_q, targets_qd = sm.reference.copy(), np.zeros(len(sm.joints))

    def run(ticks: int, torque_of) -> list[tuple[np.ndarray, np.ndarray]]:  # noqa: ANN001
        out = []
        for _ in range(ticks):
            qa, qda, _ = sim.state()
            q, qd = qa[ix], qda[ix]
            tau = torque_of(q, qd)
            # horizon (n - 1/2) P + d with n = 1 (answered before the next tick), d = 1 ms (timing.py)
            pos, vel = transform(unit, tau, q, qd, strategy="position", lead_s=0.0035, qdd=dyn.forward(q, qd, tau))
            targets_q[ix], targets_qd[ix] = pos, vel
            sim.set_targets(targets_q, targets_qd)
            sim.advance(5)
            out.append((q, qd))
        return out

    def settle(q, qd):  # noqa: ANN001
        t_ = dyn.terms(q, qd)
        return t_.H @ (100.0 * (hold - q) - 20.0 * qd) + t_.c + t_.g
    run(200, settle)
    results = []
    for joint, dtau in (("arm_left_4_joint", 1.5), ("arm_left_1_joint", -3.0), ("torso_1_joint", 6.0)):
        i = names.index(joint)
        step = np.zeros(len(names))
        step[i] = dtau
        log = run(12, lambda q, qd: dyn.gravity(q) + step)  # 60 ms
        (q1, qd1), (q2, qd2) = log[1], log[-1]
        measured = (qd2[i] - qd1[i]) / (0.005 * (len(log) - 2))
        predicted = float(np.linalg.solve(dyn.mass(q1), step)[i])
        results.append((joint, dtau, measured, predicted))
        run(200, settle)
    print("\nSTEP " + " | ".join(f"{j}: dtau={d:.1f} N·m acc measured={m:.2f} predicted={p:.2f} rad/s^2"
                                 for j, d, m, p in results))
    for joint, dtau, measured, predicted in results:
        assert measured == pytest.approx(predicted, rel=0.15), joint
