"""Constraint weights of the weighted damped pseudo-inverse (paper Eqs. 7-8, 11-18).

All functions are pure numpy on 1-D arrays over the IK joints.

- Joint limits (Eq. 7, Chan & Dubey [22]): potential
  ``h(q) = sum_i (q_max - q_min)^2 / (4 (q_max - q_i)(q_i - q_min))`` and its closed-form gradient.
- Switch (Eqs. 8 and 11): ``w_i = 1 + |g_i|`` when ``|g_i|`` grew since the previous step
  (moving toward the constraint), else 1.
- Collision potential (Eq. 12) ``f = ρ e^{-αd} d^{-β}`` and its derivative (Eq. 13).
- Composite (Eqs. 16-18): ``W_COL = mean_j W_COL_j`` over the N_c checked pairs,
  ``W = a W_JL + (1 - a) W_COL`` with ``a = 1 / (N_c + 1)``.
"""

from __future__ import annotations

import numpy as np

MIN_DISTANCE = 1e-4
"""Distances below this (m) are evaluated at it: f and ∂f/∂d are infinite at d = 0."""


def joint_limit_potential(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """h(q) of Chan & Dubey: (q_max - q_min)^2 / (4 (q_max - q)(q - q_min)), summed over joints."""
    return float(np.sum((hi - lo) ** 2 / (4.0 * (hi - q) * (q - lo))))


def joint_limit_gradient(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """∇h (Eq. 7): (q_max - q_min)^2 (2q - q_max - q_min) / (4 (q_max - q)^2 (q - q_min)^2)."""
    return (hi - lo) ** 2 * (2.0 * q - hi - lo) / (4.0 * (hi - q) ** 2 * (q - lo) ** 2)


SWITCH_TIE = 1e-9
"""Relative tolerance of the switch's Δ|g| >= 0. A gradient that did not change but for rounding (a
pair whose two bodies did not move relative to each other, a joint that did not move) counts as not
decreasing: otherwise the last bits of the arithmetic would pick the weight, and the Python and the
compiled step, which sum in different orders, would disagree."""


def switched_weights(grad: np.ndarray, prev_grad: np.ndarray) -> np.ndarray:
    """Diagonal of W_JL (Eq. 8) or W_COL_j (Eq. 11): 1 + |g| where Δ|g| >= 0, else 1 (a decrease
    within :data:`SWITCH_TIE` of |g| is a tie, i.e. Δ|g| = 0)."""
    mag, prev = np.abs(grad), np.abs(prev_grad)
    return np.where(mag - prev >= -SWITCH_TIE * prev, 1.0 + mag, 1.0)


def collision_potential(d: float | np.ndarray, rho: float, alpha: float, beta: float) -> float | np.ndarray:
    """f = ρ e^{-αd} d^{-β} (Eq. 12), d clamped at :data:`MIN_DISTANCE`."""
    d = np.maximum(d, MIN_DISTANCE)
    return rho * np.exp(-alpha * d) * d ** (-beta)


def collision_potential_derivative(d: float | np.ndarray, rho: float, alpha: float, beta: float) -> float | np.ndarray:
    """∂f/∂d = -ρ e^{-αd} d^{-β} (β/d + α) (Eq. 13), d clamped at :data:`MIN_DISTANCE`."""
    d = np.maximum(d, MIN_DISTANCE)
    return -rho * np.exp(-alpha * d) * d ** (-beta) * (beta / d + alpha)


def composite_index(n_pairs: int) -> float:
    """a = 1 / (N_c + 1) (Eq. 18)."""
    return 1.0 / (n_pairs + 1)


def composite_weights(w_jl: np.ndarray, w_col_pairs: list[np.ndarray] | np.ndarray) -> np.ndarray:
    """W = a W_JL + (1 - a) W_COL, W_COL = (1/N_c) Σ_j W_COL_j (Eqs. 16-17); W_COL = I when N_c = 0."""
    n = len(w_col_pairs)
    if n == 0:
        return w_jl.copy()
    a = composite_index(n)
    w_col = np.add.reduce(np.asarray(w_col_pairs), axis=0) / n
    return a * w_jl + (1.0 - a) * w_col
