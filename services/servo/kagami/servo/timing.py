"""Prediction horizon of the torque-to-position transformer from the robot's tick grid.

A position control unit applies a command from its next control tick on and holds it for one
robot period P; a robot state describes the joints at the end of a tick. So a command computed
from a state is in force over [n P − P, n P] after that state, where n is how many robot ticks
start between the state and the command's arrival (n = 1 when the servo answers before the
robot's next tick, 2 when it just misses it). The transformer should predict the joint position
at the middle of that interval: horizon = (n − ½) P + d, where d is the unit's own delay (its
control step: the sim's units act on the state at the start of each 1 ms physics step and close
their velocity loop implicitly, so d = 1 ms there, measured by the torque-step test). With a servo loop whose phase relative to
the robot's is arbitrary, n flips between 1 and 2 from run to run, and a fixed horizon that is a
period off injects velocity feedback of k_p·P (destabilising for stiff units on light joints).

:class:`TickGrid` learns the robot's tick phase from the state stamps (ticks sit on a grid of
period P; a state is stamped a little after its tick starts, so the smallest stamp offset modulo P
is the grid's phase) and computes n for each command. Stamps must come from this host's monotonic
clock (a robot or sim on the same machine); otherwise (stamps in the future or far in the past)
the fixed fallback horizon is used.
"""

from __future__ import annotations

from collections import deque

import numpy as np


MAX_TICKS = 3
"""Beyond this the state is too old to extrapolate from; the horizon stops growing."""


class TickGrid:
    def __init__(self, period_s: float, fallback_s: float, guard_s: float = 0.0005, unit_delay_s: float = 0.0,
                 window: int = 200) -> None:
        if not period_s > 0:
            raise ValueError("period must be positive")
        self.period_ns = int(round(period_s * 1e9))
        self.fallback_s = fallback_s
        self.guard_ns = int(guard_s * 1e9)
        self.unit_delay_s = unit_delay_s
        self._offsets: deque[int] = deque(maxlen=window)
        self.phase_ns: int | None = None
        self.local_clock = False

    def observe(self, stamp_ns: int, recv_ns: int) -> None:
        """Feed one robot state: its stamp and when it arrived (both monotonic, this host)."""
        self.local_clock = 0 <= recv_ns - stamp_ns < 1_000_000_000
        if not self.local_clock:
            return
        self._offsets.append(stamp_ns % self.period_ns)
        # the offsets cluster just above the phase; take the smallest on the circle: unwrap around
        # the median first so a phase near 0/P does not split the cluster
        arr = np.fromiter(self._offsets, dtype=np.int64)
        med = int(np.median(arr))
        centred = (arr - med + self.period_ns // 2) % self.period_ns - self.period_ns // 2
        self.phase_ns = int((med + int(centred.min())) % self.period_ns)

    def publish_offset_ns(self) -> int | None:
        """Median delay from a robot tick's start (the grid) to its state stamp."""
        if self.phase_ns is None or not self._offsets:
            return None
        arr = np.fromiter(self._offsets, dtype=np.int64)
        return int(np.median((arr - self.phase_ns) % self.period_ns))

    def next_phase_time(self, now_ns: int, offset_ns: int) -> int | None:
        """The first time after ``now_ns`` that sits ``offset_ns`` after a robot tick starts."""
        if self.phase_ns is None:
            return None
        p = self.period_ns
        base = now_ns - ((now_ns - self.phase_ns - offset_ns) % p)
        return base + p

    def ticks_until_applied(self, state_stamp_ns: int, send_ns: int) -> int:
        """n: robot ticks starting after the state's tick up to and including the one that applies
        a command sent at ``send_ns``."""
        assert self.phase_ns is not None
        p = self.period_ns
        state_tick = (state_stamp_ns - self.phase_ns) // p
        apply_tick = -((-(send_ns + self.guard_ns - self.phase_ns)) // p)  # ceil
        return max(1, int(apply_tick - state_tick))

    def horizon_s(self, state_stamp_ns: int, send_ns: int) -> float:
        """Seconds from the state to the middle of the interval in which the command is in force."""
        if not self.local_clock or self.phase_ns is None or len(self._offsets) < 10:
            return self.fallback_s
        n = min(self.ticks_until_applied(state_stamp_ns, send_ns), MAX_TICKS)
        return (n - 0.5) * self.period_ns / 1e9 + self.unit_delay_s
