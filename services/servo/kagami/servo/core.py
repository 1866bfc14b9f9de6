"""The servo's functional core: one 200 Hz tick from the newest state, the reference FIFO and
operator commands to a position command for the position-controlled robot.

Per tick: dynamics terms at the measured state (``dynamics``); the momentum observer and the
contact detector on every new state (``observer``); one reference from the jitter FIFO (``fifo``);
the mode state machine (``modes``); then the torque of the current mode —

* tracking: computed torque (Eqs. 20-22) on the reference clamped to the joint limits, blended
  from the posture at resume (``blend``);
* floating: gravity compensation only;
* halted: computed torque holding the posture at halt time with zero velocity;
* estop, or no trustworthy state (stale, non-finite result): a direct position hold of the position
  last commanded — the robot's own position loop holds it, no model involved;

saturation (``safety``) and the torque-to-position transformer (``transformer``). Inputs arrive on
other threads (``on_state``/``on_reference``/``on_command`` only store them); everything else runs
in :meth:`ServoCore.tick` on the loop thread. No Zenoh, no runtime: tested on its own.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import latch as latchmod
from . import modes
from .blend import Blend
from .control import Gains, computed_torque, gravity_compensation, resolved_acceleration
from .dynamics import Dynamics, Terms
from .fifo import JitterFifo
from .observer import ContactDetector, MomentumObserver
from .safety import (Limits, all_finite, at_mechanical_stop, bound_acceleration, clamp_reference, saturate_torque,
                     slew_limit)
from .staleness import InputAge
from .timing import TickGrid
from .transformer import Strategy, UnitParams, interval_mean_torque, transform


ACC_PREDICT_MAX = 50.0
"""rad/s²: bound on the acceleration used to predict the hold interval."""
FRICTION_EPS = 0.02
"""rad/s: velocity scale of the smoothed Coulomb friction sign."""
STOP_TOLERANCE = 0.005
"""rad: a joint this close to (or past) its URDF position limit rests against its mechanical stop."""
STATE_BACKLOG = 64
"""Robot states kept for the observer between two ticks (320 ms at 200 Hz); beyond, the oldest are
dropped (``observer_states_dropped``) and the observer restarts."""


@dataclass(frozen=True)
class CoreConfig:
    """The servo core's settings. Each is also an option of the servo service, same name and help
    (``--rate-hz``, ``KAGAMI_SERVO_RATE_HZ``): the service config nests this one."""

    rate_hz: float = field(default=200.0, metadata={
        "help": "servo loop rate, Hz (robot/command is published once per tick)"})
    kp: float = field(default=100.0, metadata={
        "help": "resolved-acceleration position gain k_p, 1/s^2 (k_v = 2 sqrt(k_p), Eq. 22)"})
    ref_timeout_s: float = field(default=0.1, metadata={
        "help": "a reference older than this halts the servo (smooth hold)"})
    state_timeout_s: float = field(default=0.5, metadata={
        "help": "a robot state older than this makes the servo hold position and halt "
                "(0.5 s: the sim stalls up to 0.2-0.7 s on a loaded machine)"})
    state_hold_s: float = field(default=0.05, metadata={
        "help": "a robot state older than this (but not yet stale): the robot's position loop "
                "holds the position last commanded until states come back, mode kept"})
    blend_s: float = field(default=1.0, metadata={
        "help": "duration of the smooth blend from the current posture on resume, s"})
    fifo_depth: int = field(default=1, metadata={
        "help": "reference FIFO priming depth, ticks (absorbs arrival jitter; adds latency: 1 tick = 5 ms)"})
    fifo_capacity: int = field(default=8, metadata={
        "help": "reference FIFO capacity; older entries are dropped"})
    observer_gain: float = field(default=40.0, metadata={
        "help": "momentum observer gain K_O, 1/s (detection time constant 1/K_O)"})
    contact_threshold: float = field(default=8.0, metadata={
        "help": "observer residual (max |r_i|, N m) that raises contact"})
    contact_release: float = field(default=4.0, metadata={
        "help": "residual below which the contact is considered gone (hysteresis)"})
    contact_ticks: int = field(default=3, metadata={
        "help": "consecutive samples above the threshold needed to raise contact"})
    lead_s: float = field(default=0.005, metadata={
        "help": "transformer prediction horizon, s, when it cannot be derived from the robot's "
                "tick grid (remote robot clock) or --adaptive-lead is off"})
    adaptive_lead: bool = field(default=True, metadata={
        "help": "derive the prediction horizon from the robot's tick grid (state stamps): "
                "(n - 1/2) robot periods, n = robot ticks until the command applies"})
    predict_acceleration: bool = field(default=True, metadata={
        "help": "transformer predicts the hold interval with the model's acceleration "
                "for the commanded torque (else constant velocity)"})
    robot_period_s: float = field(default=0.005, metadata={
        "help": "the robot's control/state period, s (the sim's 200 Hz)"})
    unit_delay_s: float = field(default=0.001, metadata={
        "help": "the position control unit's own delay added to the horizon, s (the sim's "
                "1 kHz units: one physics step)"})
    strategy: Strategy = field(default="position", metadata={
        "help": "transformer output: position (torque as a position offset τ/k_p, velocity command = "
                "measured velocity) or velocity (the paper's: actual position + velocity command q̇ + τ/k_f)"})
    auto_start: bool = field(default=True, metadata={
        "help": "enter tracking on the first fresh references after start-up (later: resume)"})
    friction_model: bool = field(default=True, metadata={
        "help": "use the URDF's joint damping/friction in the observer and as feed-forward"})
    floating_damping: float = field(default=3.0, metadata={
        "help": "floating mode: mass-scaled damping d (1/s) added to gravity compensation "
                "(τ = τ_g − d Ĥ q̇) so a pushed arm comes to rest; 0 = the paper's pure "
                "gravity compensation"})
    command_step_scale: float = field(default=2.0, metadata={
        "help": "the position command moves at most this times the joint's velocity limit times the "
                "tick period per tick (mode switches and saturation flips are ramped, not stepped); "
                "0 = unbounded"})
    ref_acc_max: float = field(default=30.0, metadata={
        "help": "bound on the reference acceleration feed-forward q̈_r, rad/s² (retargeting's "
                "second differences spike under load); 0 = unbounded"})


@dataclass(frozen=True)
class Sample:
    """A joint-space sample in the servo's joint order, with its timing and trace."""

    q: np.ndarray
    qd: np.ndarray
    third: np.ndarray
    """Measured torque (state) or reference acceleration (reference)."""
    stamp_ns: int
    recv_ns: int
    trace: Any = None
    sample_ns: int | None = None
    """When the robot measured the state (``JointState.sample_ns``), if it says; else the stamp."""

    @property
    def t_ns(self) -> int:
        return self.stamp_ns if self.sample_ns is None else self.sample_ns


@dataclass(frozen=True)
class TickResult:
    position: np.ndarray | None
    """None: no command this tick (the robot state is stale: nobody knows where the robot is, and
    a restarted robot must not receive the posture of the one before; its own watchdog holds)."""
    velocity: np.ndarray | None
    tau: np.ndarray | None
    mode_changed: bool
    trace: Any


@dataclass(frozen=True)
class Drained:
    """One tick's inputs, taken from the input threads at once."""

    state: Sample
    """The newest robot state."""
    commands: list[modes.Command]
    """Operator commands since the last tick, oldest first."""
    backlog: list[Sample]
    """Every state since the last tick, oldest first (the newest is ``state``)."""
    lost: bool
    """States were dropped from the backlog (the observer restarts)."""
    estops: int = 0
    """E-stops received up to this drain (all of them are among ``commands``)."""


@dataclass(frozen=True)
class ModeTorque:
    """The current mode's joint torque, the acceleration α its rigid-body part asks for, and the
    trace the command carries."""

    tau: np.ndarray
    alpha: np.ndarray
    trace: Any


class NameMap:
    """Maps a message's joint names onto the servo's joint order (cached per name list)."""

    def __init__(self, names: tuple[str, ...], *, allow_extra: bool) -> None:
        self.names = names
        self.allow_extra = allow_extra
        self._cache: dict[tuple[str, ...], np.ndarray] = {}

    def index(self, names: list[str] | tuple[str, ...]) -> np.ndarray:
        key = tuple(names)
        ix = self._cache.get(key)
        if ix is None:
            pos = {n: i for i, n in enumerate(key)}
            missing = [n for n in self.names if n not in pos]
            if missing:
                raise ValueError(f"missing joints: {', '.join(missing)}")
            extra = [n for n in key if n not in set(self.names)]
            if extra and not self.allow_extra:
                raise ValueError(f"unknown joints: {', '.join(extra)}")
            ix = np.array([pos[n] for n in self.names], dtype=int)
            if len(self._cache) < 16:
                self._cache[key] = ix
        return ix


class ServoCore:
    def __init__(self, dyn: Dynamics, unit: UnitParams, limits: Limits, cfg: CoreConfig, *,
                 start: modes.ModeState | None = None, latch: latchmod.Latch = "none") -> None:
        """``start``: the mode at start (default: halted, auto-start per ``cfg``); ``latch``: the
        operator latch it carries (both from the state file of the last run, :mod:`latch`)."""
        self.dyn = dyn
        self.names = dyn.names
        self.unit = unit.select(self.names)
        self.limits = limits
        self.cfg = cfg
        self.gains = Gains.critical(cfg.kp)
        self.strategy: Strategy = cfg.strategy
        n = len(self.names)
        self.fifo: JitterFifo[Sample] = JitterFifo(cfg.fifo_depth, cfg.fifo_capacity,
                                                  resync_ns=int(cfg.ref_timeout_s * 1e9))
        self.observer = MomentumObserver(n, cfg.observer_gain, max_gap_s=4.5 / cfg.rate_hz)
        self.detector = ContactDetector(cfg.contact_threshold, cfg.contact_release, cfg.contact_ticks)
        self.mode = start or modes.ModeState(auto_start=cfg.auto_start)
        self.latch: latchmod.Latch = latch
        """The operator's latch (estop / stop / none): what the state file must hold."""
        self._estop_seq = 0
        """E-stops received (any thread); the tick has applied those up to ``_estop_applied``."""
        self._estop_applied = 0
        self._estop_q: np.ndarray | None = None
        """The posture an e-stop latched on arrival (held from then on)."""
        self._state_was_fresh = True
        self._ref_source: str | None = None
        self._ref_gone = False
        """The references' publisher left the bus (its liveliness token is gone): stale at once."""
        self._slew_prev: tuple[np.ndarray, int] | None = None
        """The reference tracked at the previous tick and when (the slew limit's origin)."""
        self._pos_hold: np.ndarray | None = None
        """The target of the current position hold outside estop (no trustworthy state)."""
        self._last_cmd: np.ndarray | None = None
        """The position last commanded: what a position hold holds (the unit already tracks it, gravity
        offset included, so the hold starts without a step and the robot does not sag)."""
        self.grid = TickGrid(cfg.robot_period_s, cfg.lead_s, unit_delay_s=cfg.unit_delay_s)
        self.lead_s = cfg.lead_s
        self._state_map = NameMap(self.names, allow_extra=True)
        self._ref_map = NameMap(self.names, allow_extra=False)
        self._lock = threading.Lock()
        self._state: Sample | None = None
        self._observed: Sample | None = None
        self._backlog: deque[Sample] = deque(maxlen=STATE_BACKLOG)
        """Every state since the last tick, oldest first: the observer integrates each of them."""
        self._backlog_lost = False
        self._commands: deque[modes.Command] = deque(maxlen=16)
        self._blend: Blend | None = None
        self._hold: np.ndarray | None = None
        self._late_hold: np.ndarray | None = None
        """Posture held while the robot state is late (older than ``state_hold_s``)."""
        self._late_since_ns: int | None = None
        """When the current run of late states began (the resume blend pauses meanwhile)."""
        self._state_age = InputAge()
        self._ref_age = InputAge()
        """Ages of the newest state and reference in the servo's running time (staleness)."""
        self.residual = 0.0
        self.residual_joint = ""
        self.tracking_error_max = 0.0
        self.damping = dyn.model.damping[dyn.v_idx].copy() if cfg.friction_model else np.zeros(n)
        self.coulomb = dyn.model.friction[dyn.v_idx].copy() if cfg.friction_model else np.zeros(n)
        self.stats = {"ticks": 0, "ref_clamped": 0, "torque_saturated": 0, "nonfinite_holds": 0,
                      "state_rejected": 0, "ref_rejected": 0, "mode_changes": 0, "contacts": 0,
                      "position_holds": 0, "observer_states_dropped": 0, "state_late_holds": 0, "stop_masked": 0,
                      "ref_acc_bounded": 0, "estop_overrides": 0, "hold_relatched": 0,
                      "state_resynced": 0, "stale_no_command": 0,
                      "ref_slew_limited": 0, "command_step_bounded": 0}

    # ------------------------------------------------------------ inputs (any thread)
    def on_state(self, names: list[str], q: list[float], qd: list[float], tau: list[float], stamp_ns: int,
                 recv_ns: int, trace: Any = None, sample_ns: int | None = None) -> None:
        """Store the newest robot state (raises ValueError when joints are missing). ``sample_ns`` is
        the robot's own measurement time (the observer integrates over its intervals), when known."""
        try:
            ix = self._state_map.index(names)
        except ValueError:
            self.stats["state_rejected"] += 1
            raise
        s = Sample(np.asarray(q, float)[ix], np.asarray(qd, float)[ix], np.asarray(tau, float)[ix], stamp_ns,
                   recv_ns, trace, sample_ns)
        with self._lock:
            if self._state is not None and stamp_ns <= self._state.stamp_ns:
                # one state stamped far in the future (a fuzzer, a robot whose clock jumped) must not
                # lock out the real stream for good: once the last accepted state is older than the
                # state timeout (the servo has halted on it), the stream re-synchronises on the new one
                if recv_ns - self._state.recv_ns <= self.cfg.state_timeout_s * 1e9:
                    self.stats["state_rejected"] += 1
                    raise ValueError("robot state out of order (stamp not newer than the last one)")
                self.stats["state_resynced"] += 1
            self._state = s
            if len(self._backlog) == self._backlog.maxlen:
                self.stats["observer_states_dropped"] += 1
                self._backlog_lost = True
            self._backlog.append(s)
            self.grid.observe(stamp_ns, recv_ns)

    def on_reference(self, names: list[str], q: list[float], qd: list[float], qdd: list[float], *, source: str,
                     seq: int, stamp_ns: int, recv_ns: int, trace: Any = None) -> None:
        """Queue a joint reference (raises ValueError for a wrong joint set or out-of-order seq)."""
        try:
            ix = self._ref_map.index(names)
        except ValueError:
            self.stats["ref_rejected"] += 1
            raise
        s = Sample(np.asarray(q, float)[ix], np.asarray(qd, float)[ix], np.asarray(qdd, float)[ix], stamp_ns,
                   recv_ns, trace)
        if not self.fifo.push(s, source=source, seq=seq, stamp_ns=stamp_ns, arrival_ns=recv_ns):
            self.stats["ref_rejected"] += 1
            raise ValueError(f"reference out of order (seq {seq} from {source})")
        self._ref_source, self._ref_gone = source, False

    def on_source_gone(self, service: str) -> bool:
        """A service left the bus (its liveliness token vanished: a crash or SIGKILL is seen within
        milliseconds). When it published the references, they are stale from the next tick on,
        without waiting for ``ref_timeout_s``; True when it did."""
        if service != self._ref_source:
            return False
        self._ref_gone = True
        return True

    def on_command(self, action: modes.Command) -> None:
        if action == "estop":
            self.latch_estop()
            return
        with self._lock:
            self._commands.append(action)

    def latch_estop(self) -> np.ndarray | None:
        """The safety path (any thread, at once, not at the next tick): latch an e-stop and return
        the posture to hold — the newest measured one (None before a first state). Until the tick
        applies it, :meth:`estop_pending` makes every command the tick produces that hold."""
        with self._lock:
            self._estop_seq += 1
            self._commands.append("estop")
            if self._state is not None and (self._estop_q is None or self.mode.mode != "estop"):
                self._estop_q = self._hold_target(self._state.q)
            return None if self._estop_q is None else self._estop_q.copy()

    def estop_pending(self) -> bool:
        """An e-stop arrived that the tick has not applied yet (or applied in a tick still running)."""
        with self._lock:
            return self._estop_seq > self._estop_applied

    def estop_hold(self, res: TickResult) -> TickResult:
        """``res`` replaced by the e-stop's position hold (a tick overtaken by an e-stop)."""
        with self._lock:
            q = self._estop_q
        if q is None:
            return res
        self.stats["estop_overrides"] += 1
        return TickResult(q.copy(), np.zeros_like(q), None, True, res.trace)

    # ------------------------------------------------------------ the tick (loop thread)
    def _friction(self, qd: np.ndarray) -> np.ndarray:
        """Physical-joint losses from the URDF: viscous b q̇ plus smoothed Coulomb f_c tanh(q̇/ε)."""
        return self.damping * qd + self.coulomb * np.tanh(qd / FRICTION_EPS)

    def _friction_ff(self, q_r: np.ndarray, qd_r: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Friction feed-forward (beyond Eq. 20): the URDF's viscous b q̇ on the measured velocity and
        Coulomb f_c tanh(v/ε) on the velocity the tracking asks for, v = q̇_r + (k_p/k_v) e, so a
        joint standing still with an error is still pulled out of the Coulomb deadband (which at
        low gain would otherwise be f_c / (Ĥ_ii k_p): 0.1 rad and more on light wrist joints)."""
        v = qd_r + (self.gains.kp / self.gains.kv) * (q_r - q)
        return self.damping * qd + self.coulomb * np.tanh(v / FRICTION_EPS)

    def _observe(self, s: Sample, H: np.ndarray, C: np.ndarray, g: np.ndarray) -> None:
        if s is self._observed:
            return
        prev, self._observed = self._observed, s
        # the unit torque's mean over the interval ending at this state (the observer's zero-order
        # hold then integrates exactly that), from the unit model and the joint's motion
        tau = s.third if prev is None else interval_mean_torque(self.unit, s.third, s.q, prev.q, s.qd, prev.qd)
        r = self.observer.update(s.t_ns / 1e9, H, C, g, s.qd, tau - self._friction(s.qd))
        # a joint against its mechanical stop feels the stop's reaction torque, on that joint only (r
        # is decoupled per joint): that joint is left out of detection, the others still see a push
        at_stop = at_mechanical_stop(s.q, self.dyn.q_min, self.dyn.q_max, STOP_TOLERANCE)
        if at_stop.any():
            self.stats["stop_masked"] += 1
            r = np.where(at_stop, 0.0, r)
        i = int(np.argmax(np.abs(r)))
        self.residual = float(abs(r[i]))
        self.residual_joint = self.names[i]
        was = self.detector.contact
        if self.detector.update(self.residual) and not was:
            self.stats["contacts"] += 1

    def _observe_backlog(self, backlog: list[Sample], lost: bool) -> None:
        """Feed the observer every state that arrived since the last tick but the newest (which the
        tick observes with its own dynamics terms). A loaded servo misses ticks while the robot keeps
        publishing; observing only the newest state would integrate the torque of one interval
        over several, and that error looks like contact."""
        if lost:
            self.observer.reset()
        for s in backlog[:-1]:
            t = self.dyn.terms(s.q, s.qd, coriolis_matrix=True)
            if all_finite(t.H, t.C, t.g):
                self._observe(s, t.H, t.C, t.g)  # type: ignore[arg-type]

    def tick(self, now_ns: int) -> TickResult | None:
        """One servo period; None until a first robot state has arrived."""
        res = self._tick(now_ns)
        if res is not None and res.position is not None:
            res = self._bound_step(res)
            self._last_cmd = res.position
        return res

    def _bound_step(self, res: TickResult) -> TickResult:
        """The command moved at most ``command_step_scale`` · q̇_max · dt from the last one: a switch
        of mode (tracking → floating on a contact: the torque offset τ/k of a light wrist changes by
        0.3 rad at once), or a saturated torque flipping sign, is ramped over a few ticks."""
        last = self._last_cmd
        if last is None or not self.cfg.command_step_scale > 0 or last.shape != res.position.shape:
            return res
        out, n = slew_limit(res.position, last, self.cfg.command_step_scale * self.limits.qd_max / self.cfg.rate_hz)
        if not n:
            return res
        self.stats["command_step_bounded"] += 1
        return replace(res, position=out)

    def _hold_target(self, q: np.ndarray) -> np.ndarray:
        """What a position hold commands: the last commanded position (no step, no sag), else ``q``."""
        last = self._last_cmd
        return (q if last is None or last.shape != q.shape else last).copy()

    def _tick(self, now_ns: int) -> TickResult | None:
        drained = self._drain()
        if drained is None:
            return None
        s = drained.state
        self.stats["ticks"] += 1
        # ages in the servo's own running time: a stall of the servo is not the robot's (staleness)
        state_fresh = self._state_age.fresh(s.recv_ns, now_ns, self.cfg.state_timeout_s)
        t, fault = self._dynamics(drained, observe=state_fresh)
        ref = self.fifo.pop()
        last = self.fifo.last_arrival_ns()
        ref_fresh = self._ref_age.fresh(last, now_ns, self.cfg.ref_timeout_s) and ref is not None and not self._ref_gone
        inputs = modes.ModeInputs(ref_fresh=ref_fresh, contact=self.detector.contact,
                                  contact_clear=self.detector.clear, state_fresh=state_fresh, fault=fault)
        changed = self._update_mode(inputs, drained.commands, s.q, now_ns)
        with self._lock:
            self._estop_applied = drained.estops
        self._relatch_after_outage(state_fresh, s.q)
        self.tracking_error_max = 0.0
        mode = self.mode.mode
        if not state_fresh:
            self.stats["stale_no_command"] += 1
            return TickResult(None, None, None, changed, s.trace)
        if mode == "estop" or t is None:
            return self._position_hold(s.q, s.trace, changed)
        if (now_ns - s.recv_ns) / 1e9 > self.cfg.state_hold_s:
            return self._late_state_hold(s, changed, now_ns)
        self._states_back(now_ns)
        self._pos_hold = None
        if mode == "tracking":
            assert ref is not None
            torque = self._tracking(s, t, ref, now_ns)
        elif mode == "floating":
            torque = self._floating(s, t)
        else:
            torque = self._halted(s, t)
        return self._command(s, torque, ref_fresh, changed, now_ns)

    # ------------------------------------------------------------ the tick's steps
    def _drain(self) -> Drained | None:
        """Take this tick's inputs (operator commands are taken, and dropped, before a first state)."""
        with self._lock:
            s = self._state
            commands = list(self._commands)
            self._commands.clear()
            backlog = list(self._backlog)
            self._backlog.clear()
            lost, self._backlog_lost = self._backlog_lost, False
            estops = self._estop_seq
        return None if s is None else Drained(s, commands, backlog, lost, estops)

    def _dynamics(self, d: Drained, *, observe: bool) -> tuple[Terms | None, str | None]:
        """Dynamics terms at the newest state, and the observer fed with every state since the last
        tick (when ``observe``: the state is fresh); no terms and a fault when they are not finite."""
        s = d.state
        try:
            t = self.dyn.terms(s.q, s.qd, coriolis_matrix=True)
            if not all_finite(t.H, t.c, t.g, t.C):
                raise FloatingPointError("non-finite dynamics terms")
            if observe:
                self._observe_backlog(d.backlog, d.lost)
                self._observe(s, t.H, t.C, t.g)  # type: ignore[arg-type]
        except (FloatingPointError, np.linalg.LinAlgError, ValueError) as exc:
            return None, f"non-finite dynamics: holding ({exc})"
        return t, None

    def _update_mode(self, inputs: modes.ModeInputs, commands: list[modes.Command], q: np.ndarray,
                     now_ns: int) -> bool:
        """Step the mode state machine once per operator command (once without); True when the mode
        or its reason changed."""
        before = self.mode
        for c in commands or [None]:
            prev = self.mode
            self.mode = modes.step(self.mode, inputs, c, now_ns)
            self.latch = latchmod.latch_after(self.latch, prev.mode, self.mode.mode, c)
        if self.mode.mode == "floating" and before.mode != "floating":
            self.mode = replace(self.mode, reason=f"contact detected ({self.residual_joint}: {self.residual:.1f} N·m)")
        if self.mode.mode != before.mode:
            self.stats["mode_changes"] += 1
            self._enter(self.mode.mode, q, now_ns)
        return (self.mode.mode, self.mode.reason) != (before.mode, before.reason)

    def _relatch_after_outage(self, state_fresh: bool, q: np.ndarray) -> None:
        """Robot states back after an outage (a robot or sim restarted, a link back): in estop and
        halted the hold is re-latched at the posture the robot has now — holding the posture from
        before the outage would drive a restarted robot (a sim back at its start pose) there on its
        own. The late-state hold from before the outage goes too: a restarted robot whose first
        state reaches the tick late would otherwise be commanded back there (a restarted sim driven
        0.8 rad, tests/faults). Counted in ``hold_relatched``."""
        back = state_fresh and not self._state_was_fresh
        self._state_was_fresh = state_fresh
        if back and self.mode.mode in ("estop", "halted"):
            self._hold = q.copy()
            self._last_cmd = self._pos_hold = self._late_hold = None
            self._late_since_ns = None
            with self._lock:
                if self.mode.mode == "estop":
                    self._estop_q = q.copy()
            self.stats["hold_relatched"] += 1

    def _position_hold(self, q: np.ndarray, trace: Any, changed: bool) -> TickResult:
        """Estop, or no trustworthy state: the robot's own position loop holds the e-stop's latched
        target, or else the position last commanded when the hold began."""
        if self.mode.mode == "estop":
            with self._lock:
                if self._estop_q is None:
                    self._estop_q = self._hold_target(q)
                target = self._estop_q
        else:
            if self._pos_hold is None:
                self._pos_hold = self._hold_target(q)
            target = self._pos_hold
        self.stats["position_holds"] += 1
        return TickResult(target.copy(), np.zeros_like(target), None, changed, trace)

    def _late_state_hold(self, s: Sample, changed: bool, now_ns: int) -> TickResult:
        """The robot state is late (a stalled robot, sim or link) but not yet stale: command no torque
        computed from an old state; the robot's own position loop holds the posture of the last state
        (in halted, the halt posture) until states come back, then the mode goes on. Counted once per
        gap in ``state_late_holds``."""
        if self._late_since_ns is None:
            self._late_since_ns = now_ns
        if self._late_hold is None:
            self._late_hold = self._hold_target(s.q)
            self.stats["state_late_holds"] += 1
        return TickResult(self._late_hold.copy(), np.zeros_like(self._late_hold), None, changed, s.trace)

    def _states_back(self, now_ns: int) -> None:
        """A timely state: end any late-state hold."""
        if self._late_since_ns is not None and self._blend is not None:
            # the robot held still through the late states: the resume blend pauses with it, so the
            # command goes on from where the blend was instead of stepping by the time it lost
            self._blend = self._blend.paused(now_ns - self._late_since_ns)
        self._late_since_ns = None
        self._late_hold = None

    def _tracking(self, s: Sample, t: Terms, ref: Sample, now_ns: int) -> ModeTorque:
        """Computed torque (Eqs. 20-22) on the reference clamped to the limits, blended from the
        posture at resume, plus the friction feed-forward."""
        q_r, qd_r, clamped = clamp_reference(self.limits, ref.q, ref.qd)
        qdd_r, bounded = bound_acceleration(ref.third, self.cfg.ref_acc_max)
        self.stats["ref_clamped"] += int(clamped > 0)
        self.stats["ref_acc_bounded"] += int(bounded > 0)
        if self._blend is not None:
            if self._blend.done(now_ns):
                self._blend = None
            else:
                q_r, qd_r, qdd_r = self._blend.apply(now_ns, q_r, qd_r, qdd_r)
        q_r = self._slew(q_r, now_ns)
        alpha = resolved_acceleration(self.gains, q_r, qd_r, qdd_r, s.q, s.qd)
        tau = computed_torque(t.H, t.c, t.g, alpha) + self._friction_ff(q_r, qd_r, s.q, s.qd)
        self.tracking_error_max = float(np.max(np.abs(ref.q - s.q)))
        return ModeTorque(tau, alpha, ref.trace)

    def _slew(self, q_r: np.ndarray, now_ns: int) -> np.ndarray:
        """The reference moved at most the velocity limit times the time since the last tick."""
        prev = self._slew_prev
        if prev is None:
            out = q_r
        else:
            dt = max((now_ns - prev[1]) / 1e9, 1.0 / self.cfg.rate_hz)
            out, n = slew_limit(q_r, prev[0], self.limits.qd_max * dt)
            self.stats["ref_slew_limited"] += int(n > 0)
        self._slew_prev = (out, now_ns)
        return out

    def _floating(self, s: Sample, t: Terms) -> ModeTorque:
        """Gravity compensation only (Section VII), plus optional mass-scaled damping −d Ĥ q̇ so a
        pushed arm comes to rest instead of coasting into its limits."""
        alpha = -self.cfg.floating_damping * s.qd
        return ModeTorque(gravity_compensation(t.g) + t.H @ alpha, alpha, s.trace)

    def _halted(self, s: Sample, t: Terms) -> ModeTorque:
        """Computed torque holding the posture at halt time (or at start-up) with zero velocity."""
        if self._hold is None:
            self._hold = s.q.copy()
        zero = np.zeros_like(s.q)
        alpha = resolved_acceleration(self.gains, self._hold, zero, zero, s.q, s.qd)
        tau = computed_torque(t.H, t.c, t.g, alpha) + self._friction_ff(self._hold, zero, s.q, s.qd)
        return ModeTorque(tau, alpha, s.trace)

    def _command(self, s: Sample, m: ModeTorque, ref_fresh: bool, changed: bool, now_ns: int) -> TickResult:
        """Saturate the mode's torque and transform it into the position command; a non-finite
        command halts the servo and holds position instead."""
        tau, nsat = saturate_torque(self.limits, m.tau)
        nsat_mask = tau != m.tau
        self.stats["torque_saturated"] += int(nsat > 0)
        self.lead_s = self.grid.horizon_s(s.stamp_ns, now_ns) if self.cfg.adaptive_lead else self.cfg.lead_s
        # the acceleration the rigid-body part of the torque asks for is α itself (Eq. 20 with the
        # friction feed-forward cancelling friction); bounded, and never through a saturated joint
        qdd = np.where(nsat_mask, 0.0, np.clip(m.alpha, -ACC_PREDICT_MAX, ACC_PREDICT_MAX)) \
            if self.cfg.predict_acceleration else None
        pos, vel = transform(self.unit, tau, s.q, s.qd, strategy=self.strategy, lead_s=self.lead_s, qdd=qdd)
        if not all_finite(pos, vel, tau):
            self.stats["nonfinite_holds"] += 1
            before = self.mode
            self.mode = modes.step(self.mode, modes.ModeInputs(ref_fresh, False, True, True,
                                                               "non-finite command: holding"), None, now_ns)
            if self.mode.mode != before.mode:
                self._enter(self.mode.mode, s.q, now_ns)
            return self._position_hold(s.q, s.trace, True)
        return TickResult(pos, vel, tau, changed, m.trace)

    def _enter(self, mode: str, q: np.ndarray, now_ns: int) -> None:
        self._slew_prev = None
        if mode == "tracking":
            self._blend = Blend(q.copy(), now_ns, self.cfg.blend_s)
            self._hold = None
        elif mode in ("halted", "estop"):
            self._hold = q.copy()
            self._blend = None
            if mode == "halted":
                self.fifo.clear()
        else:
            self._blend = None
            self._hold = None

    def tick_count(self) -> int:
        return self.stats["ticks"]

    def blend_progress(self, now_ns: int) -> float | None:
        """How far the resume blend is at ``now_ns`` (0 = the posture at resume, 1 = the reference),
        counting only time the robot was not held for late states; None when no blend runs."""
        if self._blend is None:
            return None
        return self._blend.progress(now_ns if self._late_since_ns is None else self._late_since_ns)

    def counters(self) -> dict[str, int]:
        c = self.fifo.counters
        return {**self.stats, "fifo_underruns": c.underruns, "fifo_overflows": c.overflows, "fifo_drained": c.drained,
                "ref_out_of_order": c.out_of_order, "observer_resets": self.observer.resets}
