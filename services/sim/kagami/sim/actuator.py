"""The position control unit of one joint: position loop, velocity loop, torque limit (paper Fig. 4).

The paper's robot (Sec. VIII) has motor position controllers that are "hard to modify": each joint
takes a position command and closes a position feedback loop around an inner velocity feedback
loop, whose output is the motor torque. This module is that controller's transfer law, per joint,
with the robot profile's ``kp_position`` = ``kp`` [N m/rad], ``kv_velocity`` = ``kv`` [N m s/rad]
and ``torque_limit`` = ``tau_max`` [N m]::

    v_c = (kp / kv) * (q_c - q) + qd_c             position loop -> velocity command  [rad/s]
    tau = sat(kv * (v_c - qd), -tau_max, tau_max)  velocity loop -> motor torque      [N m]

so, unsaturated, ``tau = kp*(q_c - q) + kv*(qd_c - qd)``: a stiffness ``kp`` and a damping ``kv``
about the commanded trajectory (the position loop gain is ``kp/kv`` [1/s]). The
torque-to-position transformer of the servo (paper [24]-[26]) has to identify ``kp`` and ``kv``
from the outside (frequency or step response), then invert this law; the gains are never published.

In MuJoCo the law is one ``general`` actuator per joint with an affine bias (its velocity term is
integrated implicitly, so stiff velocity loops stay stable at 1 kHz)::

    force = gain * ctrl + bias1 * q + bias2 * qd,   gain = kp, bias1 = -kp, bias2 = -kv
    ctrl  = q_c + (kv / kp) * qd_c,                 force clamped to [-tau_max, tau_max]

which is algebraically identical to the cascade above (:func:`torque`); a test checks the two agree.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PositionControlUnit:
    """Gains of the position control units of a set of joints (arrays, one entry per joint).

    ``kp``: stiffness [N m/rad] (the position loop gain is ``kp/kv`` [1/s]); ``kv``: velocity loop
    gain [N m s/rad] (velocity error -> torque); ``tau_max``: torque limit [N m].
    """

    kp: np.ndarray
    kv: np.ndarray
    tau_max: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.kp)
        for name in ("kp", "kv", "tau_max"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},), got {v.shape}")
            if not np.all(np.isfinite(v)) or not np.all(v > 0):
                raise ValueError(f"{name} must be finite and positive, got {v}")
            object.__setattr__(self, name, v)

    @property
    def position_gain(self) -> np.ndarray:
        """Gain of the outer position loop, ``kp/kv`` [1/s] (position error -> velocity command)."""
        return self.kp / self.kv

    def static_deflection(self, load: np.ndarray) -> np.ndarray:
        """Steady-state position error under a constant load torque (unsaturated): ``load / kp``."""
        return np.asarray(load, dtype=float) / self.kp

    def subset(self, index: Sequence[int] | np.ndarray) -> PositionControlUnit:
        idx = np.asarray(index, dtype=int)
        return PositionControlUnit(self.kp[idx], self.kv[idx], self.tau_max[idx])


def from_params(names: Sequence[str], params: Mapping[str, object]) -> PositionControlUnit:
    """Gains for ``names`` from a mapping joint -> object with ``kp_position``, ``kv_velocity``,
    ``torque_limit`` (the robot profile's ``ActuatorParams``). Raises KeyError for a missing joint."""
    missing = [n for n in names if n not in params]
    if missing:
        raise KeyError(f"no actuator parameters for joints: {', '.join(missing)}")
    return PositionControlUnit(
        kp=np.array([float(params[n].kp_position) for n in names]),  # type: ignore[attr-defined]
        kv=np.array([float(params[n].kv_velocity) for n in names]),  # type: ignore[attr-defined]
        tau_max=np.array([float(params[n].torque_limit) for n in names]),  # type: ignore[attr-defined]
    )


def velocity_command(unit: PositionControlUnit, q_c: np.ndarray, qd_c: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Output of the position loop: ``v_c = (kp/kv) (q_c - q) + qd_c``."""
    return unit.position_gain * (q_c - q) + qd_c


def torque(unit: PositionControlUnit, q_c: np.ndarray, qd_c: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Motor torque of the cascade: ``sat(kv (v_c - qd))`` with the unit's torque limit."""
    raw = unit.kv * (velocity_command(unit, q_c, qd_c, q) - qd)
    return np.clip(raw, -unit.tau_max, unit.tau_max)


def mujoco_ctrl(unit: PositionControlUnit, q_c: np.ndarray, qd_c: np.ndarray) -> np.ndarray:
    """The MuJoCo actuator input that realises command (q_c, qd_c): ``q_c + (kv/kp) qd_c``."""
    return q_c + qd_c / unit.position_gain


def mujoco_gain_bias(kp: float, kv: float) -> tuple[float, tuple[float, float, float]]:
    """``gainprm[0]`` and ``biasprm[0:3]`` of the affine MuJoCo actuator equal to the cascade."""
    return kp, (0.0, -kp, -kv)


def closed_loop(kp: float, kv: float, inertia: float, damping: float = 0.0) -> tuple[float, float]:
    """Natural frequency [rad/s] and damping ratio of one unsaturated unit driving ``inertia``.

    ``I qdd + (kv + d) qd + kp q = kp q_c`` -> ``wn = sqrt(kp / I)``, ``zeta = (kv + d) / (2 sqrt(kp I))``.
    """
    wn = float(np.sqrt(kp / inertia))
    zeta = float((kv + damping) / (2.0 * np.sqrt(kp * inertia)))
    return wn, zeta
