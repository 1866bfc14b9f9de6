"""Experiment 2 of the paper (Sec. IX, Fig. 7), compliant hybrid control, end to end on real
processes: perception (synthetic operator), sync, retarget, servo and the MuJoCo sim on a TestBus.

While the robot tracks the operator, a person pushes the left hand (a 40 N ``sim/wrench``); the
servo's momentum observer senses it and the servo goes *floating* (gravity compensation): the
arm yields far more than the servo's tracking stiffness would let it. The operator resumes (the
console's ``servo/command`` resume); tracking comes back through the minimum-jerk blend, without a
jump. During the quiet tracking periods before and after, there is not a single contact (the
observer does not false-trigger on a loaded machine). Last, the sim is killed: the servo halts on
the stale robot state. Every check is a measured quantity (modes and their stamps, hand positions
by forward kinematics of the sim's measured state, joint velocities, command steps, counters).
"""

from __future__ import annotations

import signal
import time

import numpy as np
import pinocchio as pin
import pytest

from kagami.protocol import ContactReport, ExternalWrench, JointCommand, JointReference, JointState, ServiceHealth, \
    ServoCommand, ServoStatus
from kagami.servo.robot import ServoRobot
from kagami.servo.staleness import STALE_WALL_MARGIN_S

pytestmark = [pytest.mark.slow]

SERVO = ("--ref-timeout-s", "1.0")
"""The reference timeout is raised because a loaded 2-core machine starves sync/retarget for more
than 100 ms now and then, under two extra busy loops for more than 0.5 s (a *reference stale*
halt: safe, but not this experiment). Everything else is the servo's default, the state timeout
and the contact detector included."""
HAND = "arm_left_7_link"
GESTURE = "raise_both"
"""Both arms raised out to the sides: the hands are clear of the body and every joint is ≥ 39 mrad
from its stop. Other gestures make real contacts the servo rightly floats on: with ``idle`` the
hanging gripper touches the thigh now and then (sim/contacts: leg_left_3_link against
gripper_left_motor_single_link); ``point`` and ``reach_forward`` lean the torso to within 2-13 mrad
of its pitch stop, which a loaded machine's tracking error reaches."""
PUSH_N = np.array([40.0, 0.0, 0.0])  # forward on the raised left hand: a person pushing the arm away
PUSH_S = 0.8
"""Long enough that the arm floats for most of the push even when a loaded machine detects it late
(0.5 s once gave 248 mm floating against 187 mm of tracking deflection: detected late in the push)."""
QUIET_S = 5.0
DETECT_BOUND_S = 1.0
"""Push sent → servo floating. Observer time constant 1/K_O = 25 ms, 3-sample debounce (15 ms),
transport and a loaded machine's stalls: measured 30-60 ms (printed as ``detect_ms``). A loaded
2-core machine stalls a process for a few hundred ms (measured 613 ms once, issue 14), so the bound
is generous: within the push (0.5 s simulated, longer on the wall clock when the sim falls behind)."""
BLEND_S = 1.0
STATE_TIMEOUT_S = 0.5  # the servo's default --state-timeout-s
KP = 100.0  # the servo's default resolved-acceleration gain, 1/s²


class Arm:
    """Forward kinematics and the tracking-mode compliance of the servo at a measured posture."""

    def __init__(self) -> None:
        self.robot = ServoRobot.load("talos")
        self.names = list(self.robot.names)
        self.model = self.robot.model.model
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(HAND)

    def q(self, msg: JointState) -> np.ndarray:
        return np.array([msg.q[msg.names.index(n)] for n in self.names])

    def qd(self, msg: JointState) -> np.ndarray:
        return np.array([msg.qd[msg.names.index(n)] for n in self.names])

    def hand(self, q: np.ndarray) -> np.ndarray:
        qf, _ = self.robot.dynamics.full(q)
        pin.framesForwardKinematics(self.model, self.data, qf)
        return self.data.oMf[self.frame].translation.copy()

    def tracking_deflection(self, q: np.ndarray, force: np.ndarray, seconds: float) -> float:
        """Peak hand deflection under ``force`` for ``seconds`` if the servo kept tracking: with
        computed torque the error obeys ë + k_v ė + k_p e = Ĥ⁻¹ Jᵀ f (Eqs. 20-22, critically damped,
        ω = √k_p), so a push held for T deflects the hand at most J Δq_static (1 − (1 + ωT) e^{−ωT}),
        Δq_static = (Ĥ k_p)⁻¹ Jᵀ f (the response rises monotonically while the push lasts)."""
        qf, _ = self.robot.dynamics.full(q)
        J6 = pin.computeFrameJacobian(self.model, self.data, qf, self.frame, pin.LOCAL_WORLD_ALIGNED)
        J = J6[:3, self.robot.dynamics.v_idx]
        H = self.robot.dynamics.terms(q, np.zeros_like(q)).H
        dq = np.linalg.solve(H * KP, J.T @ force)
        w = np.sqrt(KP)
        return float(np.linalg.norm(J @ dq)) * (1.0 - (1.0 + w * seconds) * np.exp(-w * seconds))


def _quiet(status: list[ServoStatus]) -> tuple[int, list[str]]:
    """Number of statuses in a window that show a contact or floating, and what they said."""
    bad = [m for m in status if m.contact or m.mode == "floating"]
    return len(bad), [f"{m.mode}: {m.reason} (residual {m.residual:.1f})" for m in bad[:5]]


def _window(col, t0: int, t1: int) -> list:  # noqa: ANN001
    return [m for m in col.messages if t0 <= m.header.stamp_ns < t1]


def _transitions(status: list[ServoStatus]) -> list[tuple[str, str]]:
    return [(m.mode, m.reason) for a, m in zip(status, status[1:]) if (a.mode, a.reason) != (m.mode, m.reason)]


def _touches(reports: list[ContactReport]) -> set[tuple[str, str]]:
    """Robot body pairs the sim saw in contact (ground truth) in some reports."""
    return {(c.body, c.other) for r in reports for c in r.contacts if np.linalg.norm(c.force) > 1.0}


def test_compliant_hybrid_control(bus, start_service):
    arm = Arm()
    status = bus.collect("servo/status", ServoStatus)
    states = bus.collect("robot/state", JointState)
    commands = bus.collect("robot/command", JointCommand)
    truth = bus.collect("sim/contacts", ContactReport)
    health = bus.collect("health/servo", ServiceHealth)
    refs = bus.collect("retarget/reference", JointReference)
    sim_health = bus.collect("health/sim", ServiceHealth)
    sim = start_service("sim", timeout=90)
    start_service("servo", *SERVO, timeout=90)
    start_service("retarget", timeout=90)
    start_service("sync", timeout=90)
    start_service("perception", "--body", "synthetic", "--gesture", GESTURE, timeout=90)
    wrench = bus.publisher("sim/wrench", ExternalWrench)
    cmd = bus.publisher("servo/command", ServoCommand)
    assert wrench.wait_matched(10) and cmd.wait_matched(10)
    status.wait_for(lambda m: m.mode == "tracking", 60)
    time.sleep(BLEND_S + 2.0)  # start blend done, the operator's posture reached
    # Start-up is the heaviest load (five processes loading models) and the approach from the start
    # posture to the raised arms is the fastest motion: the sim may stall past the state timeout
    # (halted) or the torso reach its pitch stop (a real contact, floating). As at any halt or
    # contact, the operator resumes, until the stack tracks steadily; then the experiment starts.
    startup_interruptions = 0
    deadline = time.monotonic() + 40.0
    while time.monotonic() < deadline:
        n0 = len(status.messages)
        time.sleep(2.0)
        window = status.messages[n0:]
        if window and all(m.mode == "tracking" for m in window):
            break
        startup_interruptions += 1
        status.wait_for(lambda m: m.header.stamp_ns > time.monotonic_ns() - 200_000_000 and not m.contact, 10)
        cmd.put(ServoCommand(header=cmd.header(), action="resume", reason="operator"))
        status.wait_for(lambda m: m.mode == "tracking", 5)
        time.sleep(BLEND_S)
    assert status.messages[-1].mode == "tracking", _transitions(status.messages)

    # --- quiet tracking: not one contact
    t0 = time.monotonic_ns()
    time.sleep(QUIET_S)
    t1 = time.monotonic_ns()
    quiet_a = _window(status, t0, t1)
    assert len(quiet_a) >= 0.5 * 10 * QUIET_S, f"only {len(quiet_a)} statuses in {QUIET_S} s"
    n_bad, what = _quiet(quiet_a)
    assert n_bad == 0, f"false contacts while tracking quietly: {what}; sim contacts {_touches(_window(truth, t0, t1))}"
    assert all(m.mode == "tracking" for m in quiet_a), {(m.mode, m.reason) for m in quiet_a}
    residual_quiet = max(m.residual for m in quiet_a)

    # --- a push on the hand is detected: floating
    q_push = arm.q(states.messages[-1])
    hand0 = arm.hand(q_push)
    n_states = len(states.messages)
    t_push = time.monotonic_ns()
    wrench.put(ExternalWrench(header=wrench.header(), body=HAND, force=PUSH_N.tolist(), duration_s=PUSH_S))
    try:
        floating = status.wait_for(lambda m: m.mode == "floating" and m.header.stamp_ns > t_push, 3)
    except TimeoutError:
        raise AssertionError(f"push not detected; residuals "
                             f"{[round(m.residual, 1) for m in _window(status, t_push, time.monotonic_ns())]}") from None
    detect_s = (floating.header.stamp_ns - t_push) / 1e9
    assert floating.reason.startswith("contact detected")
    assert detect_s < DETECT_BOUND_S, f"floating {detect_s * 1000:.0f} ms after the push"

    # --- the arm yields: much further than the servo's tracking stiffness would allow
    time.sleep(PUSH_S + 0.7)
    applied = [c for c in truth.messages if c.header.stamp_ns >= t_push and HAND in c.applied]
    assert applied, "the sim never reported the push as applied"
    peak = max(float(np.linalg.norm(arm.hand(arm.q(m)) - hand0)) for m in states.messages[n_states:])
    stiff = arm.tracking_deflection(q_push, PUSH_N, PUSH_S)
    assert peak > 2.0 * stiff, f"hand moved {peak * 1000:.0f} mm floating, tracking would give ≤ {stiff * 1000:.0f} mm"
    assert status.messages[-1].mode == "floating"  # stays floating: only a resume leaves it

    # --- the operator resumes once the contact is gone; tracking returns without a jump
    status.wait_for(lambda m: m.header.stamp_ns > time.monotonic_ns() - 200_000_000 and not m.contact, 5)
    deadline = time.monotonic() + 8.0  # the operator resumes once the pushed arm has come to rest
    while time.monotonic() < deadline and max(float(np.max(arm.qd(m) ** 2)) for m in states.messages[-40:]) > 0.2**2:
        time.sleep(0.05)
    pre = states.messages[-20:]
    qd_pre = max(float(np.max(np.abs(arm.qd(m)))) for m in pre)
    cmd.put(ServoCommand(header=cmd.header(), action="resume", reason="operator"))
    try:
        resumed = status.wait_for(lambda m: m.mode == "tracking" and m.reason == "resumed from floating", 5)
    except TimeoutError:
        raise AssertionError(f"resume failed: {status.messages[-1]}") from None
    t_res = resumed.header.stamp_ns
    q_resume = arm.q([m for m in states.messages if m.header.stamp_ns <= t_res][-1])  # the blend's start
    time.sleep(BLEND_S + 0.5)
    blend_states = _window(states, t_res, t_res + int(BLEND_S * 1e9))
    qd = np.array([np.abs(arm.qd(m)) for m in blend_states])
    gap = float(np.max(np.abs(arm.q(blend_states[-1]) - q_resume)))
    blend_refs = _window(refs, t_res - 50_000_000, t_res + int(BLEND_S * 1e9))
    rq = np.array([[r.q[r.names.index(n)] for n in arm.names] for r in blend_refs])
    rt = np.array([r.header.stamp_ns for r in blend_refs]) / 1e9
    k = 4  # reference speed over 20 ms windows (single-frame differences are noisy under load)
    ref_speed = float(np.max(np.abs(rq[k:] - rq[:-k]) / (rt[k:] - rt[:-k])[:, None])) if len(rq) > k else 0.0
    # min-jerk peak speed 1.875 Δq / T, plus the reference's own motion, plus tracking and sim noise
    speed_bound = 1.875 * gap / BLEND_S + ref_speed + 0.3
    early = qd[: max(1, len(qd) // 50)]  # first ~20 ms
    assert early.max() < qd_pre + 0.3, f"velocity step at resume: {early.max():.2f} rad/s (before {qd_pre:.2f})"
    jf = int(np.argmax(qd.max(axis=0)))
    peak_joint = f"{arm.names[jf]} {qd.max():.2f} rad/s (its gap {abs(arm.q(blend_states[-1])[jf] - q_resume[jf]):.2f} rad)"
    blend_cmds = _window(commands, t_res, t_res + int(BLEND_S * 1e9))
    pos = np.array([[c.position[c.names.index(n)] for n in arm.names] for c in blend_cmds])
    first = float(np.max(np.abs(pos[0] - q_resume)))
    j1 = int(np.argmax(np.abs(pos[0] - q_resume)))
    assert first < 0.1, (f"first command after resume {first:.3f} rad from the posture (gap {gap:.2f}): {arm.names[j1]} "
                         f"posture {q_resume[j1]:.3f} commands {np.round(pos[:5, j1], 3).tolist()} states "
                         f"{np.round([arm.q(m)[j1] for m in blend_states[:5]], 3).tolist()}; "
                         f"before {np.round([arm.q(m)[j1] for m in states.messages[n_states:]][::25], 2).tolist()} "
                         f"sim {sim_health.messages[-1].counters}")
    dt = np.diff([c.header.stamp_ns for c in blend_cmds]) / 1e9
    steps = np.max(np.abs(np.diff(pos, axis=0)), axis=1)
    # a command moves by the blend's speed over the time since the previous one, plus the change of
    # the torque offset τ/k_p,unit riding on it (up to a few centiradians on the light head and wrist
    # units under load); a jump would be the posture gap, ~1 rad after this push
    step_bound = speed_bound * np.maximum(dt, 0.005) + 0.05
    assert gap > 0.3, f"the push moved the arm only {gap:.2f} rad: the jump check would mean nothing"
    # a robot state late by more than --state-hold-s (a stalled sim) makes the servo hold the last
    # posture (zero velocity command) and then go on with the blend: those transitions are not the
    # blend's steps (the robot held still meanwhile); the blend's own commands must be most of them
    hold = np.array([c.velocity is not None and not any(c.velocity) for c in blend_cmds])
    own = ~(hold[1:] | hold[:-1])
    assert own.sum() > 0.5 * len(own), f"{hold.sum()} of {len(hold)} commands in the blend were holds"
    over = own & (steps >= step_bound)
    worst = int(np.argmax(np.where(own, steps - step_bound, -np.inf)))
    jumper = arm.names[int(np.argmax(np.abs(pos[worst + 1] - pos[worst])))]
    assert not over.any(), f"{jumper} command step {steps[worst]:.3f} rad > {step_bound[worst]:.3f} (gap {gap:.2f})"
    steps = steps[own]
    # the blend joins the reference: the servo's own tracking error |q_r − q| falls below 0.1 rad
    # (within 3 s of the blend's end on a loaded machine), tracking all along
    try:
        joined = status.wait_for(lambda m: m.header.stamp_ns > t_res + int(BLEND_S * 1e9) and m.mode == "tracking"
                                 and m.tracking_error_max < 0.1, 3 + BLEND_S)
    except TimeoutError:
        raise AssertionError(f"tracking error {status.messages[-1].tracking_error_max:.2f} rad after the blend; "
                             f"{_transitions(status.messages)[-4:]}") from None
    assert all(m.mode == "tracking" for m in _window(status, t_res, joined.header.stamp_ns + 1)), \
        _transitions(status.messages)[-4:]
    join_s = (joined.header.stamp_ns - t_res) / 1e9

    # --- quiet tracking again: not one contact
    t2 = time.monotonic_ns()
    time.sleep(QUIET_S)
    quiet_b = _window(status, t2, time.monotonic_ns())
    n_bad, what = _quiet(quiet_b)
    assert n_bad == 0, f"false contacts after resume: {what}; sim contacts {_touches(_window(truth, t2, t2 + 10**10))}"
    assert all(m.mode == "tracking" for m in quiet_b), {(m.mode, m.reason) for m in quiet_b}
    t3 = time.monotonic_ns()
    # the servo's own count of raised contacts did not move during either quiet window (its 1 Hz
    # health reports inside the window)
    for a, b in ((t0, t1), (t2, t3)):
        inside = _window(health, a, b)
        assert len(inside) >= 2, f"{len(inside)} servo health reports in a {QUIET_S} s window"
        assert inside[-1].counters["contacts"] == inside[0].counters["contacts"], "contacts raised while quiet"

    # --- a dead robot halts the servo (the stale-state safety still works)
    last_state = states.messages[-1].header.stamp_ns
    sim.signal(signal.SIGKILL)
    halted = status.wait_for(lambda m: m.mode == "halted" and m.header.stamp_ns > last_state, 5)
    assert halted.reason == "robot state stale"
    last_state = max(m.header.stamp_ns for m in states.messages)
    halt_s = (halted.header.stamp_ns - last_state) / 1e9
    # at the timeout plus a tick while the servo ticks (tests/servo: test_servo_observer_timing); a
    # loaded machine may stall the servo itself, whose bound is the timeout plus the wall margin
    assert halt_s < STATE_TIMEOUT_S + STALE_WALL_MARGIN_S + 0.15, f"halted {halt_s * 1000:.0f} ms after the last state"
    print(f"\nCOMPLIANT detect_ms={detect_s * 1000:.0f} hand_disp_floating_mm={peak * 1000:.0f} "
          f"tracking_stiffness_disp_mm={stiff * 1000:.1f} force_N={np.linalg.norm(PUSH_N):.0f} "
          f"residual_quiet_max_Nm={max(residual_quiet, max(m.residual for m in quiet_b)):.1f} "
          f"push_residual_Nm={floating.residual:.1f} resume_peak_speed={peak_joint!r} speed_bound={speed_bound:.2f} "
          f"resume_gap_rad={gap:.2f} max_cmd_step_rad={steps.max():.3f} halt_after_last_state_ms={halt_s * 1000:.0f} "
          f"join_s={join_s:.2f} startup_interruptions={startup_interruptions} blend_hold_commands={int(hold.sum())}")
