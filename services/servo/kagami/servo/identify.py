"""Identification of the position control unit (paper Section VIII: "through frequency response
analysis or identification of the individual motor controller, the transformer has to be
identified previously").

Excitation: every joint gets an independent random piecewise-constant position offset and
velocity command (steps held ``hold_s``), around a start posture and inside the joint limits;
the step transients excite the velocity loop, the plateaus the position loop, the velocity
commands the feed-forward path. Fit: per joint, linear least squares of the measured actuator
torque on the unit model's regressors

    τ = k_p (q_c − q) + k_f q̇_c − k_d q̇ + b          (transformer.unit_torque, unsaturated)

A plateau of samples at the largest measured torque magnitude is the unit's saturation: those
samples (and any within 3 % of it) are excluded and the plateau level becomes τ_max. Pairing each
state with the command in effect is the caller's job (``cli.pair_samples``). Outliers (samples paired with the wrong command, e.g. while the robot's watchdog held it) are
trimmed: refits without residuals beyond 4 robust standard deviations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .transformer import UnitParams


@dataclass(frozen=True)
class Excitation:
    """Commands per tick: positions and velocities (T × n) and a per-tick 'changed' flag."""

    q_c: np.ndarray
    qd_c: np.ndarray
    changed: np.ndarray


def excitation(q0: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, *, amplitude: float, velocity: float,
               hold_s: float, duration_s: float, rate_hz: float, seed: int = 0, margin: float = 0.05) -> Excitation:
    """Random steps of position offset (±amplitude rad) and velocity command (±velocity rad/s)."""
    rng = np.random.default_rng(seed)
    n = len(q0)
    ticks = int(round(duration_s * rate_hz))
    hold = max(1, int(round(hold_s * rate_hz)))
    lo = np.minimum(q_min + margin, q0)
    hi = np.maximum(q_max - margin, q0)
    q_c = np.empty((ticks, n))
    qd_c = np.empty((ticks, n))
    changed = np.zeros(ticks, dtype=bool)
    for start in range(0, ticks, hold):
        stop = min(ticks, start + hold)
        q_c[start:stop] = np.clip(q0 + amplitude * rng.uniform(-1, 1, n), lo, hi)
        qd_c[start:stop] = velocity * rng.uniform(-1, 1, n)
        changed[start] = True
    return Excitation(q_c, qd_c, changed)


def _solve(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return coef


def fit_joint(q_c: np.ndarray, qd_c: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
              use_velocity: bool = True) -> tuple[float, float, float, float, float, float]:
    """Fit one joint: returns (k_p, k_d, k_f, b, τ_max, rms residual). τ_max is inf when no
    saturation was seen. Raises ValueError when the data cannot identify the unit."""
    if len(tau) < 20:
        raise ValueError(f"too few samples to identify ({len(tau)})")
    cols = [q_c - q, -qd, np.ones_like(q)]
    if use_velocity and np.ptp(qd_c) > 0:
        cols.insert(1, qd_c)
    A = np.column_stack(cols)
    peak = float(np.max(np.abs(tau)))
    plateau = np.abs(tau) > 0.99 * peak
    tau_max = np.inf
    keep = np.ones(len(tau), dtype=bool)
    if np.count_nonzero(plateau) >= max(3, len(tau) // 100):  # a saturation plateau, not a lone maximum
        tau_max = float(np.median(np.abs(tau[plateau])))
        keep = np.abs(tau) < 0.97 * tau_max
    if np.count_nonzero(keep) < 20:
        raise ValueError("almost every sample is saturated: lower the excitation amplitude")
    coef = _solve(A[keep], tau[keep])
    for _ in range(3):  # trimmed refits: drop samples paired with the wrong command (robot hold, lag)
        r = np.abs(A @ coef - tau)
        sigma = 1.4826 * float(np.median(r[keep])) + 1e-9
        inlier = keep & (r < 4.0 * sigma + 0.01 * peak)
        if np.count_nonzero(inlier) < 20 or np.array_equal(inlier, keep):
            break
        keep = inlier
        coef = _solve(A[keep], tau[keep])
    if len(cols) == 4:
        kp, kf, kd, b = coef
    else:
        (kp, kd, b), kf = coef, 0.0
    rms = float(np.sqrt(np.mean((A[keep] @ coef - tau[keep]) ** 2)))
    if not (np.isfinite(kp) and kp > 0):
        raise ValueError(f"fit gave a non-positive position gain ({kp:.3g}): excitation too weak or torque not measured")
    return float(kp), float(kd), float(kf), float(b), tau_max, rms


def fit_unit(names: list[str], q_c: np.ndarray, qd_c: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
             meta: dict | None = None) -> UnitParams:
    """Fit every joint (arrays T × n, one row per state sample with the command in effect)."""
    n = len(names)
    out = {k: np.empty(n) for k in ("kp", "kd", "kf", "bias", "tau_max", "fit_rms")}
    for i, name in enumerate(names):
        try:
            vals = fit_joint(q_c[:, i], qd_c[:, i], q[:, i], qd[:, i], tau[:, i])
        except ValueError as exc:
            raise ValueError(f"joint {name}: {exc}") from None
        for k, v in zip(("kp", "kd", "kf", "bias", "tau_max", "fit_rms"), vals):
            out[k][i] = v
    return UnitParams(tuple(names), **out, meta=meta)
