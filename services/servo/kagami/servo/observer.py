"""Contact detection: a generalized-momentum residual observer with a hysteresis detector.

The paper (Section VII) switches to floating mode when "a kinematic disturbance observer senses
that one of the robot's upper limbs might have come in physical contact". We use the momentum
residual (De Luca & Mattone 2003), which compares the momentum the model predicts from the
applied joint torque with the measured momentum:

    p = Ĥ(q) q̇
    r(t) = K_O [ p(t) − p(0) − ∫₀ᵗ (τ + Ĉᵀ(q, q̇) q̇ − τ̂_g(q) + r) ds ]

With Eq. 19 and Ḣ = C + Cᵀ this gives ṙ = K_O (τ_ext − r): r is the external joint torque
(−Jᵀf_e) seen through a first-order filter of time constant 1/K_O, per joint and decoupled.
Why this rather than comparing predicted and measured accelerations: it needs no differentiated
velocity (no acceleration noise), its output is in N·m per joint so thresholds mean something
physical, and its detection delay is bounded by the filter constant. τ is the measured actuator
torque of ``JointState`` (falling back to the commanded torque), so transformer error is not
mistaken for contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class MomentumObserver:
    """Discrete momentum residual, updated once per new robot state."""

    def __init__(self, n: int, gain: float, max_gap_s: float = 0.05) -> None:
        if not gain > 0:
            raise ValueError(f"observer gain must be positive, got {gain}")
        self.gain = gain
        self.max_gap_s = max_gap_s
        self.r = np.zeros(n)
        self._p0: np.ndarray | None = None
        self._integral = np.zeros(n)
        self._last_t: float | None = None
        self._last_smooth = np.zeros(n)
        self.resets = 0

    def reset(self) -> None:
        """Restart from the next sample (counted in ``resets`` when it was running)."""
        if self._p0 is not None:
            self.resets += 1
        self._p0 = None
        self._integral[:] = 0.0
        self.r[:] = 0.0
        self._last_t = None

    def update(self, t: float, H: np.ndarray, C: np.ndarray, g: np.ndarray, qd: np.ndarray,
               tau: np.ndarray) -> np.ndarray:
        """Feed one sample at time ``t`` (s, when the state was measured); returns the residual r (N·m per joint).

        The integral advances by the *measured* interval dt = t − t_prev (never a nominal period:
        under load states arrive 2–8 ms apart instead of 5 ms). The actuator torque is integrated
        with the backward (zero-order-hold) rule ∫τ ≈ dt·τ(t_k): a position-controlled robot
        applies each command at the start of its tick and holds it, so the torque reported with a
        state is the torque of the interval that *ends* at that state, and it steps at the
        interval's start. The state's smooth terms Ĉᵀq̇ − τ̂_g use the trapezoid rule. The
        trapezoid rule on the torque would average the two ends of the interval instead, which is
        wrong by Δτ·dt/2 at every torque step: under load (late commands, jumping reference
        accelerations) torque steps of 90 N·m in 7 ms made that error 10 N·m, a false contact
        (measured; see services/servo/README.md). ``tau`` is therefore the torque *of the interval*
        ending at ``t``: the servo core passes its mean from the unit model
        (``transformer.interval_mean_torque``), a plain torque sample also works (held torque).

        A gap longer than ``max_gap_s`` (a lost or late state: the integral would be wrong, and a
        wrong integral looks like contact) or time going backwards restarts the observer.
        """
        p = H @ qd
        smooth = C.T @ qd - g  # a function of the state: continuous, integrated with the trapezoid rule
        if self._p0 is None or self._last_t is None or not (0.0 < t - self._last_t <= self.max_gap_s):
            if self._p0 is not None:
                self.resets += 1
            self._p0 = p
            self._integral[:] = 0.0
            self.r[:] = 0.0
            self._last_t = t
            self._last_smooth = smooth
            return self.r
        dt = t - self._last_t
        self._last_t = t
        # zero-order hold on the held actuator torque, trapezoid on the state's smooth terms
        self._integral += dt * (tau + 0.5 * (smooth + self._last_smooth) + self.r)
        self._last_smooth = smooth
        self.r = self.gain * (p - self._p0 - self._integral)
        return self.r


@dataclass
class ContactDetector:
    """Hysteresis on the residual's largest magnitude over the monitored joints.

    Contact is raised after ``ticks_on`` consecutive samples above ``on`` and cleared only when
    the residual falls below ``off`` (< ``on``).
    """

    on: float
    off: float
    ticks_on: int = 2
    contact: bool = False
    _above: int = 0

    def __post_init__(self) -> None:
        if not 0 <= self.off < self.on:
            raise ValueError(f"need 0 <= release ({self.off}) < threshold ({self.on})")
        if self.ticks_on < 1:
            raise ValueError("ticks_on must be >= 1")

    def update(self, residual: float) -> bool:
        if residual > self.on:
            self._above += 1
            if self._above >= self.ticks_on:
                self.contact = True
        else:
            self._above = 0
            if residual < self.off:
                self.contact = False
        return self.contact

    @property
    def clear(self) -> bool:
        return not self.contact
