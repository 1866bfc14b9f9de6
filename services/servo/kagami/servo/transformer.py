"""Torque-to-position transformer (paper Section VIII, Fig. 4): the inverse model of the robot's
position control unit, and the unit model it inverts.

The position control unit of each joint is modelled as a position loop and a velocity loop
around the motor (the right block of Fig. 4), which in parallel form delivers

    τ = sat( k_p (q_c − q) + k_f q̇_c − k_d q̇ + b,  ±τ_max )

for a position command q_c and velocity command q̇_c (k_f = k_d when the unit takes velocity
feed-forward, 0 when it ignores it). The parameters are *identified* (``identify.py``), never read
from the robot's source. The transformer inverts this model so the joint delivers a desired τ_d:

* ``velocity`` strategy (the paper's): command the actual position (q_c = q̂, the position loop
  contributes nothing) and the instantaneous velocity command q̇_c = (τ_d + k_d q̇ − b) / k_f;
* ``position`` strategy (units without velocity input): q̇_c = q̇ when k_f > 0 (the velocity loop
  is neutral) and q_c = q̂ + (τ_d − (k_f − k_d) q̇ − b) / k_p.

q̂ = q + q̇ h + ½ q̈ h² (and q̂̇ = q̇ + q̈ h, used in place of q̇ above) predicts the joint over the
command's hold interval: h reaches the middle of the interval in which the held command is in force
(``timing.TickGrid``), and q̈ is the acceleration the model predicts for τ_d, so the *average*
delivered torque over the hold equals τ_d even while the joint accelerates.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

Strategy = Literal["position", "velocity"]
FORMAT = "kagami-servo-unit-params/1"


@dataclass(frozen=True)
class UnitParams:
    """Identified position control unit parameters, per joint (arrays in ``names`` order)."""

    names: tuple[str, ...]
    kp: np.ndarray
    kd: np.ndarray
    kf: np.ndarray
    bias: np.ndarray
    tau_max: np.ndarray
    fit_rms: np.ndarray
    """RMS torque residual of the fit (N·m), a quality figure."""
    meta: dict | None = None

    def __post_init__(self) -> None:
        n = len(self.names)
        for f in ("kp", "kd", "kf", "bias", "tau_max", "fit_rms"):
            a = getattr(self, f)
            if a.shape != (n,):
                raise ValueError(f"unit params: {f} has shape {a.shape}, expected ({n},)")
            if not np.all(np.isfinite(a) | (np.isinf(a) & (f == "tau_max"))):
                raise ValueError(f"unit params: {f} must be finite")
        if np.any(self.kp <= 0):
            bad = [self.names[i] for i in np.flatnonzero(self.kp <= 0)]
            raise ValueError(f"unit params: position gain must be positive (joints {', '.join(bad)})")

    def select(self, names: list[str] | tuple[str, ...]) -> UnitParams:
        """The parameters of ``names`` in that order (KeyError naming the missing joints)."""
        index = {n: i for i, n in enumerate(self.names)}
        missing = [n for n in names if n not in index]
        if missing:
            raise KeyError(f"unit parameters lack joints: {', '.join(missing)} (re-run `kagami servo identify`)")
        ix = np.array([index[n] for n in names], dtype=int)
        return UnitParams(tuple(names), self.kp[ix], self.kd[ix], self.kf[ix], self.bias[ix], self.tau_max[ix],
                          self.fit_rms[ix], self.meta)

    def takes_velocity(self) -> bool:
        """True when every joint's unit honours a velocity command (identified k_f clearly > 0)."""
        return bool(np.all(self.kf > 0.2 * np.maximum(self.kd, 1e-9)))

    def default_strategy(self) -> Strategy:
        """``position``: the torque rides on the position command, the velocity command (when the
        unit takes one) follows the measured velocity. Preferred over ``velocity`` because robots
        clamp velocity commands to the joint velocity limit, which would cut the delivered torque
        (q̇_c = q̇ + τ/k_f exceeds it for large torques), while the position offset τ/k_p is small."""
        return "position"

    # ------------------------------------------------------------ file format
    def to_json(self) -> dict:
        return {"format": FORMAT, "meta": self.meta or {}, "joints": {
            n: {"kp": float(self.kp[i]), "kd": float(self.kd[i]), "kf": float(self.kf[i]), "bias": float(self.bias[i]),
                "tau_max": None if not np.isfinite(self.tau_max[i]) else float(self.tau_max[i]),
                "fit_rms": float(self.fit_rms[i])}
            for i, n in enumerate(self.names)}}

    @staticmethod
    def from_json(data: dict) -> UnitParams:
        if data.get("format") != FORMAT:
            raise ValueError(f"not a unit parameter file (format {data.get('format')!r}, expected {FORMAT!r})")
        joints = data["joints"]
        names = tuple(joints)

        def col(k: str, none: float = np.nan) -> np.ndarray:
            return np.array([none if joints[n][k] is None else float(joints[n][k]) for n in names])
        return UnitParams(names, col("kp"), col("kd"), col("kf"), col("bias"), col("tau_max", np.inf), col("fit_rms"),
                          data.get("meta") or {})

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_json(), indent=2) + "\n")

    @staticmethod
    def load(path: Path) -> UnitParams:
        try:
            return UnitParams.from_json(json.loads(Path(path).read_text()))
        except (KeyError, TypeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path}: malformed unit parameter file: {exc}") from None


def unit_torque(p: UnitParams, q_c: np.ndarray, qd_c: np.ndarray | None, q: np.ndarray,
                qd: np.ndarray) -> np.ndarray:
    """The modelled position control unit: torque it delivers for a command at state (q, q̇)."""
    vel = np.zeros_like(q) if qd_c is None else qd_c
    return np.clip(p.kp * (q_c - q) + p.kf * vel - p.kd * qd + p.bias, -p.tau_max, p.tau_max)


def interval_mean_torque(p: UnitParams, tau_end: np.ndarray, q: np.ndarray, q_prev: np.ndarray, qd: np.ndarray,
                         qd_prev: np.ndarray) -> np.ndarray:
    """Mean unit torque over one robot interval, from the torque sampled at its end.

    The unit holds its command (q_c, q̇_c) over the interval, so by its own law
    τ(s) − τ_end = k_p (q_end − q(s)) + k_d (q̇_end − q̇(s)): a joint moving at 1 rad/s through a
    5 ms interval changes a stiff unit's torque by k_p·5 mrad (10-30 N·m on the torso), and the end
    sample alone is biased by half of that for as long as the motion lasts. With the joint moving
    linearly over the interval, the mean is ½(τ_start + τ_end), τ_start = τ_end + k_p Δq + k_d Δq̇
    (saturated like the unit). Used by the momentum observer (``observer.py``).
    """
    start = np.clip(tau_end + p.kp * (q - q_prev) + p.kd * (qd - qd_prev), -p.tau_max, p.tau_max)
    return 0.5 * (tau_end + start)


def predicted_state(q: np.ndarray, qd: np.ndarray, horizon_s: float,
                    qdd: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(q̂, q̂̇) = (q + q̇ h + ½ q̈ h², q̇ + q̈ h): the joint state at the middle of the coming hold
    interval, with q̈ the acceleration the model predicts for the commanded torque (or none)."""
    h = max(horizon_s, 0.0)
    if qdd is None:
        return q + qd * h, qd.copy()
    return q + qd * h + 0.5 * qdd * h * h, qd + qdd * h


def transform(p: UnitParams, tau_d: np.ndarray, q: np.ndarray, qd: np.ndarray, *, strategy: Strategy,
              age_s: float = 0.0, lead_s: float = 0.0,
              qdd: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Position (and velocity) command that makes the unit deliver ``tau_d`` (inverse of :func:`unit_torque`
    at the predicted state over the hold interval, horizon ``age_s + lead_s``).

    ``qdd`` (the model's Ĥ⁻¹(τ − Ĉq̇ − τ̂_g)) extends the prediction to the acceleration the torque
    itself causes; without it an accelerating joint runs ahead of the held command and the unit's
    own loops eat part of the torque. ``tau_d`` should already be within ±τ_max.
    """
    q_hat, v_hat = predicted_state(q, qd, age_s + lead_s, qdd)
    if strategy == "velocity":
        if np.any(p.kf <= 0):
            raise ValueError("velocity strategy needs a unit that takes velocity commands (k_f > 0)")
        return q_hat, (tau_d + p.kd * v_hat - p.bias) / p.kf
    if strategy == "position":
        if np.all(p.kf > 0):
            return q_hat + (tau_d - (p.kf - p.kd) * v_hat - p.bias) / p.kp, v_hat
        return q_hat + (tau_d + p.kd * v_hat - p.bias) / p.kp, None
    raise ValueError(f"unknown transformer strategy {strategy!r}")
