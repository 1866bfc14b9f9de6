"""How many physics steps one loop tick runs, and the real-time factor.

Paced mode (``speed > 0``): simulated time follows ``speed`` x wall time since the start; a tick
runs the steps that bring it level, at most ``max_lag_s`` (0.25 s) of simulated time (beyond that the lag
is dropped and counted: the simulation slows down instead of bursting), and at most ``max_steps`` per
tick when given: a sim that fell behind (its process descheduled on a busy machine) catches up over
several ticks, publishing its state on every one, instead of stepping the whole lag in one tick
that delays the next state by its compute (issue 14). Free-running
(``speed == 0``): the caller steps in chunks until its time budget for the tick is spent.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass
class Pacer:
    """Simulated-time schedule of a paced simulation (times in seconds)."""

    dt: float
    speed: float
    max_lag_s: float = 0.25
    max_steps: int | None = None
    """At most this many steps per tick (None: the whole lag at once)."""

    def __post_init__(self) -> None:
        if not self.dt > 0:
            raise ValueError("dt must be positive")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError("max_steps must be at least 1")
        if self.speed < 0:
            raise ValueError("speed must be >= 0 (0 = free-running)")
        self.wall0: float | None = None
        self.sim0 = 0.0
        self.lag_drops = 0

    @property
    def free(self) -> bool:
        return self.speed == 0

    def steps_due(self, wall: float, sim_time: float) -> int:
        """Steps to run now so that simulated time reaches ``speed * (wall - start)``."""
        if self.free:
            raise ValueError("a free-running simulation has no schedule")
        if self.wall0 is None:
            self.wall0, self.sim0 = wall, sim_time
            return 0
        target = self.sim0 + self.speed * (wall - self.wall0)
        behind = target - sim_time
        if behind > self.max_lag_s:  # overloaded: drop the backlog rather than burst
            self.lag_drops += 1
            self.wall0, self.sim0 = wall - self.max_lag_s / self.speed, sim_time
            behind = self.max_lag_s
        steps = max(0, int(behind / self.dt + 0.5))
        return steps if self.max_steps is None else min(steps, self.max_steps)

    def wall_at(self, sim_time: float) -> float | None:
        """The wall time (same clock as ``steps_due``'s) at which the schedule reaches ``sim_time``:
        when a state of that simulated time "was measured". None before the first tick and when
        free-running (no schedule)."""
        if self.free or self.wall0 is None:
            return None
        return self.wall0 + (sim_time - self.sim0) / self.speed


class RealTimeFactor:
    """Simulated seconds per wall second over a sliding window of (wall, sim) samples."""

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = window_s
        self._samples: deque[tuple[float, float]] = deque()

    def add(self, wall: float, sim_time: float) -> None:
        self._samples.append((wall, sim_time))
        while len(self._samples) > 2 and wall - self._samples[0][0] > self.window_s:
            self._samples.popleft()

    def value(self) -> float:
        if len(self._samples) < 2:
            return 0.0
        (w0, s0), (w1, s1) = self._samples[0], self._samples[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0
