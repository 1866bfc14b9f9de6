"""Smooth resume: blend from the posture at resume time to the live reference.

    q_b = q_0 + s(u) (q_r − q_0),  u = (t − t_0) / T,  s(u) = 10u³ − 15u⁴ + 6u⁵

s is the minimum-jerk quintic: s(0)=0, s(1)=1 and its first and second derivatives vanish at both
ends, so the blended reference starts exactly at the current posture (no jump) and joins the
reference without a velocity or acceleration step. Velocities and accelerations are the exact time
derivatives of q_b, so the computed-torque feed-forward stays consistent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def min_jerk(u: float) -> tuple[float, float, float]:
    """s(u), ds/du, d²s/du² of the quintic, clamped to [0, 1]."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    s = u**3 * (10 - 15 * u + 6 * u**2)
    ds = 30 * u**2 * (1 - u) ** 2
    dds = 60 * u * (1 - u) * (1 - 2 * u)
    return s, ds, dds


@dataclass(frozen=True)
class Blend:
    """A blend that started at ``t0_ns`` from posture ``q0`` and lasts ``duration_s``."""

    q0: np.ndarray
    t0_ns: int
    duration_s: float

    def progress(self, now_ns: int) -> float:
        """u = (t − t_0) / T, clamped to [0, 1] (1 at once for T <= 0)."""
        if self.duration_s <= 0:
            return 1.0
        return min(1.0, max(0.0, (now_ns - self.t0_ns) / 1e9 / self.duration_s))

    def paused(self, pause_ns: int) -> Blend:
        """The same blend resumed after a pause of ``pause_ns`` (its clock stood still meanwhile)."""
        return Blend(self.q0, self.t0_ns + pause_ns, self.duration_s)

    def done(self, now_ns: int) -> bool:
        return self.progress(now_ns) >= 1.0

    def apply(self, now_ns: int, q_r: np.ndarray, qd_r: np.ndarray,
              qdd_r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The blended (q, q̇, q̈) at ``now_ns``."""
        T = self.duration_s
        if T <= 0:
            return q_r, qd_r, qdd_r
        s, ds, dds = min_jerk(self.progress(now_ns))
        sd, sdd = ds / T, dds / T**2
        d = q_r - self.q0
        return (self.q0 + s * d,
                s * qd_r + sd * d,
                s * qdd_r + 2 * sd * qd_r + sdd * d)
