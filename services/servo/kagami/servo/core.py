"""The servo's functional core: one 200 Hz tick from the newest state, the reference FIFO and
operator commands to a position command for the position-controlled robot.

Per tick: dynamics terms at the measured state (``dynamics``); the momentum observer and the
contact detector on every new state (``observer``); one reference from the jitter FIFO (``fifo``);
the mode state machine (``modes``); then the torque of the current mode —

* tracking: computed torque (Eqs. 20-22) on the reference clamped to the joint limits, blended
  from the posture at resume (``blend``);
* floating: gravity compensation only;
* halted: computed torque holding the posture at halt time with zero velocity;
* estop, or no trustworthy state (stale, non-finite result): a direct position hold of the latched
  posture — the robot's own position loop holds it, no model involved;

saturation (``safety``) and the torque-to-position transformer (``transformer``). Inputs arrive on
other threads (``on_state``/``on_reference``/``on_command`` only store them); everything else runs
in :meth:`ServoCore.tick` on the loop thread. No Zenoh, no runtime: tested on its own.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from . import modes
from .blend import Blend
from .control import Gains, computed_torque, gravity_compensation, resolved_acceleration
from .dynamics import Dynamics
from .fifo import JitterFifo
from .observer import ContactDetector, MomentumObserver
from .safety import Limits, all_finite, at_mechanical_stop, bound_acceleration, clamp_reference, saturate_torque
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
    rate_hz: float = 200.0
    kp: float = 100.0
    ref_timeout_s: float = 0.1
    state_timeout_s: float = 0.5
    state_hold_s: float = 0.05
    blend_s: float = 1.0
    fifo_depth: int = 1
    fifo_capacity: int = 8
    observer_gain: float = 40.0
    contact_threshold: float = 8.0
    contact_release: float = 4.0
    contact_ticks: int = 3
    lead_s: float = 0.005
    adaptive_lead: bool = True
    predict_acceleration: bool = True
    robot_period_s: float = 0.005
    unit_delay_s: float = 0.001
    strategy: Strategy | None = None
    auto_start: bool = True
    friction_model: bool = True
    floating_damping: float = 3.0
    ref_acc_max: float = 30.0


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
    position: np.ndarray
    velocity: np.ndarray | None
    tau: np.ndarray | None
    mode_changed: bool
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
    def __init__(self, dyn: Dynamics, unit: UnitParams, limits: Limits, cfg: CoreConfig) -> None:
        self.dyn = dyn
        self.names = dyn.names
        self.unit = unit.select(self.names)
        self.limits = limits
        self.cfg = cfg
        self.gains = Gains.critical(cfg.kp)
        self.strategy: Strategy = cfg.strategy or self.unit.default_strategy()
        n = len(self.names)
        self.fifo: JitterFifo[Sample] = JitterFifo(cfg.fifo_depth, cfg.fifo_capacity)
        self.observer = MomentumObserver(n, cfg.observer_gain, max_gap_s=4.5 / cfg.rate_hz)
        self.detector = ContactDetector(cfg.contact_threshold, cfg.contact_release, cfg.contact_ticks)
        self.mode = modes.ModeState(auto_start=cfg.auto_start)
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
                      "ref_acc_bounded": 0}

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
                self.stats["state_rejected"] += 1
                raise ValueError("robot state out of order (stamp not newer than the last one)")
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

    def on_command(self, action: modes.Command) -> None:
        with self._lock:
            self._commands.append(action)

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

    def _position_hold(self, q: np.ndarray, trace: Any, changed: bool) -> TickResult:
        if self._hold is None:
            self._hold = q.copy()
        self.stats["position_holds"] += 1
        return TickResult(self._hold.copy(), np.zeros_like(self._hold), None, changed, trace)

    def _late_state_hold(self, s: Sample, changed: bool) -> TickResult:
        """The robot state is late (a stalled robot, sim or link) but not yet stale: command no torque
        computed from an old state; the robot's own position loop holds the posture of the last state
        (in halted, the halt posture) until states come back, then the mode goes on. Counted once per
        gap in ``state_late_holds``."""
        if self._late_hold is None:
            self._late_hold = (self._hold if self.mode.mode == "halted" and self._hold is not None else s.q).copy()
            self.stats["state_late_holds"] += 1
        return TickResult(self._late_hold.copy(), np.zeros_like(self._late_hold), None, changed, s.trace)

    def tick(self, now_ns: int) -> TickResult | None:
        """One servo period; None until a first robot state has arrived."""
        with self._lock:
            s = self._state
            commands = list(self._commands)
            self._commands.clear()
            backlog = list(self._backlog)
            self._backlog.clear()
            lost, self._backlog_lost = self._backlog_lost, False
        if s is None:
            return None
        self.stats["ticks"] += 1
        # ages in the servo's own running time: a stall of the servo is not the robot's (staleness)
        state_fresh = self._state_age.fresh(s.recv_ns, now_ns, self.cfg.state_timeout_s)
        fault = None
        try:
            t = self.dyn.terms(s.q, s.qd, coriolis_matrix=True)
            if not all_finite(t.H, t.c, t.g, t.C):
                raise FloatingPointError("non-finite dynamics terms")
            if state_fresh:
                self._observe_backlog(backlog, lost)
                self._observe(s, t.H, t.C, t.g)  # type: ignore[arg-type]
        except (FloatingPointError, np.linalg.LinAlgError, ValueError) as exc:
            fault, t = f"non-finite dynamics: holding ({exc})", None
        ref = self.fifo.pop()
        last = self.fifo.last_arrival_ns()
        ref_fresh = self._ref_age.fresh(last, now_ns, self.cfg.ref_timeout_s) and ref is not None
        inputs = modes.ModeInputs(ref_fresh=ref_fresh, contact=self.detector.contact,
                                  contact_clear=self.detector.clear, state_fresh=state_fresh, fault=fault)
        before = self.mode
        for c in commands or [None]:
            self.mode = modes.step(self.mode, inputs, c, now_ns)
        if self.mode.mode == "floating" and before.mode != "floating":
            self.mode = replace(self.mode, reason=f"contact detected ({self.residual_joint}: {self.residual:.1f} N·m)")
        changed = (self.mode.mode, self.mode.reason) != (before.mode, before.reason)
        if self.mode.mode != before.mode:
            self.stats["mode_changes"] += 1
            self._enter(self.mode.mode, s.q, now_ns)
        self.tracking_error_max = 0.0
        mode = self.mode.mode
        if mode == "estop" or t is None or not state_fresh:
            return self._position_hold(s.q, s.trace, changed)
        if (now_ns - s.recv_ns) / 1e9 > self.cfg.state_hold_s:
            if self._late_since_ns is None:
                self._late_since_ns = now_ns
            return self._late_state_hold(s, changed)
        if self._late_since_ns is not None and self._blend is not None:
            # the robot held still through the late states: the resume blend pauses with it, so the
            # command goes on from where the blend was instead of stepping by the time it lost
            self._blend = self._blend.paused(now_ns - self._late_since_ns)
        self._late_since_ns = None
        self._late_hold = None
        if mode == "tracking":
            assert ref is not None
            q_r, qd_r, clamped = clamp_reference(self.limits, ref.q, ref.qd)
            qdd_r, bounded = bound_acceleration(ref.third, self.cfg.ref_acc_max)
            self.stats["ref_clamped"] += int(clamped > 0)
            self.stats["ref_acc_bounded"] += int(bounded > 0)
            if self._blend is not None:
                if self._blend.done(now_ns):
                    self._blend = None
                else:
                    q_r, qd_r, qdd_r = self._blend.apply(now_ns, q_r, qd_r, qdd_r)
            alpha = resolved_acceleration(self.gains, q_r, qd_r, qdd_r, s.q, s.qd)
            tau = computed_torque(t.H, t.c, t.g, alpha) + self._friction_ff(q_r, qd_r, s.q, s.qd)
            self.tracking_error_max = float(np.max(np.abs(ref.q - s.q)))
            trace = ref.trace
        elif mode == "floating":
            # gravity compensation only (Section VII), plus optional mass-scaled damping −d Ĥ q̇ so a
            # pushed arm comes to rest instead of coasting into its limits
            alpha = -self.cfg.floating_damping * s.qd
            tau = gravity_compensation(t.g) + t.H @ alpha
            trace = s.trace
        else:  # halted: hold the posture at halt time (or at start-up), zero velocity
            if self._hold is None:
                self._hold = s.q.copy()
            zero = np.zeros_like(s.q)
            alpha = resolved_acceleration(self.gains, self._hold, zero, zero, s.q, s.qd)
            tau = computed_torque(t.H, t.c, t.g, alpha) + self._friction_ff(self._hold, zero, s.q, s.qd)
            trace = s.trace
        tau_raw = tau
        tau, nsat = saturate_torque(self.limits, tau)
        nsat_mask = tau != tau_raw
        self.stats["torque_saturated"] += int(nsat > 0)
        self.lead_s = self.grid.horizon_s(s.stamp_ns, now_ns) if self.cfg.adaptive_lead else self.cfg.lead_s
        # the acceleration the rigid-body part of the torque asks for is α itself (Eq. 20 with the
        # friction feed-forward cancelling friction); bounded, and never through a saturated joint
        qdd = np.where(nsat_mask, 0.0, np.clip(alpha, -ACC_PREDICT_MAX, ACC_PREDICT_MAX)) \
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
        return TickResult(pos, vel, tau, changed, trace)

    def _enter(self, mode: str, q: np.ndarray, now_ns: int) -> None:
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
