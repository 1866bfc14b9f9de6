"""Scheduled external wrenches: a person pushing a robot body for a while (``sim/wrench``).

A push is a force and a torque in the world frame, applied at the body's centre of mass
(MuJoCo ``xfrc_applied``) from its start until start + duration, in simulation time. Pushes on the
same body add up. Forces above ``max_force`` (torques above ``max_torque``) are scaled down to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Push:
    body: str
    body_id: int
    force: np.ndarray
    torque: np.ndarray
    start: float
    end: float


def _cap(v: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    n = float(np.linalg.norm(v))
    if n > limit:
        return v * (limit / n), True
    return v, False


class WrenchSchedule:
    """Active pushes and the ``xfrc_applied`` rows they produce at a simulation time."""

    def __init__(self, nbody: int, max_force: float = 500.0, max_torque: float = 100.0) -> None:
        self.nbody = nbody
        self.max_force = max_force
        self.max_torque = max_torque
        self.pushes: list[Push] = []
        self.capped = 0

    def add(self, body: str, body_id: int, force: np.ndarray, torque: np.ndarray, start: float,
            duration: float) -> Push:
        if not 0 < body_id < self.nbody:
            raise ValueError(f"body id {body_id} out of range")
        if not duration > 0:
            raise ValueError(f"duration must be positive, got {duration}")
        f, cf = _cap(np.asarray(force, dtype=float).reshape(3), self.max_force)
        t, ct = _cap(np.asarray(torque, dtype=float).reshape(3), self.max_torque)
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(t))):
            raise ValueError("non-finite wrench")
        self.capped += int(cf) + int(ct)
        push = Push(body, body_id, f, t, start, start + duration)
        self.pushes.append(push)
        return push

    def active(self, t: float) -> list[Push]:
        """Pushes acting at time ``t`` (start <= t < end); expired ones are forgotten."""
        self.pushes = [p for p in self.pushes if p.end > t]
        return [p for p in self.pushes if p.start <= t]

    def xfrc(self, t: float) -> np.ndarray:
        """(nbody, 6) array: force then torque per body, world frame, summed over active pushes."""
        out = np.zeros((self.nbody, 6))
        for p in self.active(t):
            out[p.body_id, :3] += p.force
            out[p.body_id, 3:] += p.torque
        return out

    def next_change(self, t: float) -> float:
        """The earliest start or end after ``t`` (inf when none): where the wrench changes."""
        times = [x for p in self.pushes for x in (p.start, p.end) if x > t]
        return min(times, default=float("inf"))
