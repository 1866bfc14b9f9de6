"""Accumulated speech nudges (paper Section V): p_d = p_r + [0 ... Δp_i^T ... 0]^T.

Each nudge adds its displacement to its descriptor's offset Δp_i (robot base frame, metres) until
a stop, emergency stop or reset clears them all. The offset's length is clamped to
``max_offset_m``. Changes are ramped linearly over ``ramp_ns`` (a 5 cm nudge becomes a short
smooth motion, not a step). ``selected`` is the descriptor last commanded by speech: the one
whose entry s_i of the selection matrix s is set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Ramp:
    """Offset moving linearly from ``start`` (at ``t0_ns``) to ``end`` over the ramp time."""

    start: np.ndarray
    end: np.ndarray
    t0_ns: int

    def at(self, now_ns: int, ramp_ns: int) -> np.ndarray:
        if ramp_ns <= 0 or now_ns >= self.t0_ns + ramp_ns:
            return self.end
        s = max(now_ns - self.t0_ns, 0) / ramp_ns
        return self.start + s * (self.end - self.start)

    def done(self, now_ns: int, ramp_ns: int) -> bool:
        return ramp_ns <= 0 or now_ns >= self.t0_ns + ramp_ns


def clamp_norm(v: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    """``v`` scaled down to length ``limit`` if longer; and whether it was."""
    n = float(np.linalg.norm(v))
    if n > limit:
        return v * (limit / n), True
    return v, False


class NudgeAccumulator:
    """Per-descriptor accumulated offsets with ramps, and the selected descriptor."""

    def __init__(self, ramp_ns: int, max_offset_m: float) -> None:
        if max_offset_m <= 0:
            raise ValueError("max_offset_m must be positive")
        self.ramp_ns = ramp_ns
        self.max_offset_m = max_offset_m
        self._ramps: dict[str, Ramp] = {}
        self.selected: str | None = None
        self.clamped = 0

    def add(self, descriptor: str, displacement: np.ndarray, now_ns: int) -> np.ndarray:
        """Add a nudge; returns the descriptor's new (clamped) target offset."""
        ramp = self._ramps.get(descriptor)
        current = ramp.at(now_ns, self.ramp_ns) if ramp else np.zeros(3)
        goal = (ramp.end if ramp else np.zeros(3)) + np.asarray(displacement, float)
        goal, clamped = clamp_norm(goal, self.max_offset_m)
        self.clamped += int(clamped)
        self._ramps[descriptor] = Ramp(current, goal, now_ns)
        self.selected = descriptor
        return goal

    def clear(self, now_ns: int) -> None:
        """Stop/reset: every offset ramps back to zero; nothing stays selected."""
        self._ramps = {d: Ramp(r.at(now_ns, self.ramp_ns), np.zeros(3), now_ns) for d, r in self._ramps.items()}
        self.selected = None

    def offsets(self, now_ns: int) -> list[tuple[str, np.ndarray]]:
        """Current offsets (finished ramps back to zero are forgotten)."""
        for d in [d for d, r in self._ramps.items() if not r.end.any() and r.done(now_ns, self.ramp_ns)]:
            del self._ramps[d]
        return [(d, r.at(now_ns, self.ramp_ns)) for d, r in self._ramps.items()]
