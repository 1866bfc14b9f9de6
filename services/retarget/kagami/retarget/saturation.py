"""Per-joint velocity saturation in the null space of the task (Flacco, De Luca, Khatib, "Motion
control of redundant robots under joint constraints: saturation in the null space", ICRA 2012),
applied to the weighted damped pseudo-inverse of Eq. 6.

Eq. 6 gives q̇ = W⁻¹Jᵀ(JW⁻¹Jᵀ + λ²I)⁻¹ b with b = v_d + K_p e. When some joints would leave their
velocity box [lo, hi] (the joint's velocity limit, intersected with what keeps it inside its position
band over the step), scaling the whole q̇ down (the paper's implementation choice) slows every joint
and the hand lags. Saturation in the null space instead fixes the most violating joint at its bound
and solves Eq. 6 again for the remaining joints with the saturated joints' contribution removed from
the task:

    q̇_s = clip(q̇_j),   b' = b - J_s q̇_s,   q̇_f = W_f⁻¹J_fᵀ(J_f W_f⁻¹J_fᵀ + λ²I)⁻¹ b'

repeated (one joint per round, the largest excess relative to its velocity limit first) until every
joint is inside its box. The free joints pick up the motion the saturated joints cannot make, so the
task is met whenever the remaining joints can still meet it. The result is always inside the box.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Solve = Callable[[np.ndarray, np.ndarray], np.ndarray]


def damped_solve(J: np.ndarray, b: np.ndarray, w: np.ndarray, damping: float, solve: Solve = np.linalg.solve) -> np.ndarray:
    """Eq. 6: W⁻¹Jᵀ(JW⁻¹Jᵀ + λ²I)⁻¹ b for the diagonal W = diag(w)."""
    winv_jt = (J / w).T
    A = J @ winv_jt
    A.flat[::len(b) + 1] += damping**2
    return winv_jt @ solve(A, b)


def worst_excess(qd: np.ndarray, lo: np.ndarray, hi: np.ndarray, scale: np.ndarray, free: np.ndarray) -> int:
    """Index of the free joint furthest outside [lo, hi] relative to ``scale`` (its velocity limit),
    -1 when every free joint is inside (ties: the lowest index)."""
    excess = np.maximum(qd - hi, lo - qd) / scale
    excess[~free] = 0.0
    j = int(np.argmax(excess))
    return j if excess[j] > 0.0 else -1


def saturate_in_null_space(J: np.ndarray, b: np.ndarray, w: np.ndarray, damping: float, qd: np.ndarray,
                           lo: np.ndarray, hi: np.ndarray, scale: np.ndarray,
                           solve: Solve = np.linalg.solve) -> tuple[np.ndarray, int]:
    """Saturate q̇ (Eq. 6's solution ``qd`` of J, b, w, λ) into [lo, hi] joint by joint, re-solving
    for the free joints each time (module doc). Returns the saturated q̇ and how many joints were
    fixed at a bound (0: ``qd`` was inside the box, returned unchanged)."""
    free = np.ones(len(qd), dtype=bool)
    qd = qd.copy()
    rhs = b
    n_sat = 0
    while True:
        j = worst_excess(qd, lo, hi, scale, free)
        if j < 0:
            return qd, n_sat
        qd[j] = min(max(qd[j], lo[j]), hi[j])
        free[j] = False
        n_sat += 1
        rhs = rhs - J[:, j] * qd[j]
        if not free.any():
            return qd, n_sat
        qd[free] = damped_solve(J[:, free], rhs, w[free], damping, solve)
