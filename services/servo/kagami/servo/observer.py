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
        self._last_beta: np.ndarray | None = None
        self.resets = 0

    def reset(self) -> None:
        self._p0 = None
        self._integral[:] = 0.0
        self.r[:] = 0.0
        self._last_t = None
        self._last_beta = None

    def update(self, t: float, H: np.ndarray, C: np.ndarray, g: np.ndarray, qd: np.ndarray,
               tau: np.ndarray) -> np.ndarray:
        """Feed one sample at time ``t`` (s); returns the residual r (N·m per joint).

        τ, q and q̇ are samples of continuous signals (the measured actuator torque), so the
        integral uses the trapezoid rule between consecutive samples.

        A gap longer than ``max_gap_s`` (a lost or late state: the integral would be wrong, and a
        wrong integral looks like contact) or time going backwards restarts the observer.
        """
        p = H @ qd
        beta = tau + C.T @ qd - g
        if self._p0 is None or self._last_t is None or not (0.0 < t - self._last_t <= self.max_gap_s):
            if self._p0 is not None:
                self.resets += 1
            self._p0 = p
            self._integral[:] = 0.0
            self.r[:] = 0.0
            self._last_t = t
            self._last_beta = beta
            return self.r
        dt = t - self._last_t
        self._last_t = t
        self._integral += dt * (0.5 * (beta + self._last_beta) + self.r)  # trapezoid on sampled signals
        self._last_beta = beta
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
