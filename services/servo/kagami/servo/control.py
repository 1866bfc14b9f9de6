"""Computed-torque control law (paper Section VII, Eqs. 20-22).

    τ = Ĥ(q) α + Ĉ(q, q̇) q̇ + τ̂_g(q)              (20)
    α = q̈_r + k_v ė + k_p e,  e = q_r − q        (22)
    k_v = 2 √k_p                                 (critical damping, as in the paper)

With an exact model the closed loop becomes ë + k_v ė + k_p e = 0 per joint: two poles at −√k_p,
no overshoot. Floating mode keeps only the gravity term (τ = τ̂_g).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Gains:
    """Resolved-acceleration gains k_p (1/s²) and k_v (1/s)."""

    kp: float
    kv: float

    @staticmethod
    def critical(kp: float) -> Gains:
        """k_v = 2√k_p: the critically damped choice of the paper."""
        if not (math.isfinite(kp) and kp > 0):
            raise ValueError(f"k_p must be positive and finite, got {kp}")
        return Gains(kp=kp, kv=2.0 * math.sqrt(kp))


def resolved_acceleration(gains: Gains, q_r: np.ndarray, qd_r: np.ndarray, qdd_r: np.ndarray,
                          q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """α = q̈_r + k_v ė + k_p e (Eq. 22)."""
    return qdd_r + gains.kv * (qd_r - qd) + gains.kp * (q_r - q)


def computed_torque(H: np.ndarray, c: np.ndarray, g: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """τ = Ĥ α + Ĉq̇ + τ̂_g (Eq. 20); ``c`` is the Coriolis/centrifugal vector Ĉ(q, q̇) q̇."""
    return H @ alpha + c + g


def gravity_compensation(g: np.ndarray) -> np.ndarray:
    """Floating mode: τ = τ̂_g(q) — compensates gravity, tracks nothing (Section VII)."""
    return g.copy()
