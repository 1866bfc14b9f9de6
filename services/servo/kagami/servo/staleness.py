"""How old the servo's newest input is, counted on the servo's own running time (issue 14).

A stream is stale when no newer message has arrived for its timeout (``state_timeout_s``,
``ref_timeout_s``). Measured on the wall clock alone, a servo that was itself descheduled — a busy
2-core machine stalled the servo's process for 0.88 s while the sim published every 5 ms (measured
with ``bench/servo_load.py``-style probes, 12 CPU hogs) — wakes up to the message it had before the
stall, the newer ones still queued behind its own loop, and would halt a healthy robot. So of each
interval between two servo ticks at most ``credit_s`` counts toward an input's age: at the servo's
rate the age is the wall age exactly (intervals of 5 ms, far below the credit), and a stall of the
servo costs the robot at most one credit.

Safety is kept by a wall bound: an input older than its timeout plus ``wall_margin_s`` on the wall
clock is stale however the servo ticked, so a dead source halts a ticking servo within its timeout
(plus a tick) and a starved servo within the timeout plus the margin. Meanwhile a late state
already makes the servo command a position hold (``state_hold_s``, wall clock: no torque from an
old state) and the sim holds on its own command watchdog. Pure bookkeeping, one per stream.
"""

from __future__ import annotations

from dataclasses import dataclass

OWN_STALL_CREDIT_S = 0.05
"""Of each interval between two servo ticks, at most this much counts toward an input's age (ten
servo periods at 200 Hz: the jitter of a loaded machine counts fully, a stall of the servo does not)."""
STALE_WALL_MARGIN_S = 1.5
"""An input older than its timeout plus this on the wall clock is stale regardless (the safety bound)."""


@dataclass
class InputAge:
    """Age of the newest message of one input stream, in servo running time (see the module doc)."""

    credit_s: float = OWN_STALL_CREDIT_S
    wall_margin_s: float = STALE_WALL_MARGIN_S

    def __post_init__(self) -> None:
        if not (self.credit_s > 0 and self.wall_margin_s >= 0):
            raise ValueError("credit_s must be positive and wall_margin_s >= 0")
        self._credit_ns = int(self.credit_s * 1e9)
        self._last_tick_ns: int | None = None
        self._arrival_ns: int | None = None
        self._age_ns = 0

    def update(self, arrival_ns: int | None, now_ns: int) -> int | None:
        """Call once per servo tick with the newest message's arrival time (None: none yet); its
        age in running time, ns (None without a message)."""
        prev, self._last_tick_ns = self._last_tick_ns, now_ns
        if arrival_ns is None:
            return None
        if prev is None:  # the first tick: the wall age (no interval between two ticks yet)
            self._arrival_ns = arrival_ns
            self._age_ns = max(0, now_ns - arrival_ns)
        elif arrival_ns != self._arrival_ns:  # a newer message: its age since arrival, credited since the last tick
            self._arrival_ns = arrival_ns
            self._age_ns = max(0, prev - arrival_ns) + min(max(0, now_ns - max(arrival_ns, prev)), self._credit_ns)
        else:
            self._age_ns += min(max(0, now_ns - prev), self._credit_ns)
        return self._age_ns

    def fresh(self, arrival_ns: int | None, now_ns: int, timeout_s: float) -> bool:
        """Update, then: is the newest message younger than ``timeout_s`` (running time) and than
        ``timeout_s`` + ``wall_margin_s`` (wall clock)? False without a message."""
        age = self.update(arrival_ns, now_ns)
        if age is None or arrival_ns is None:
            return False
        return age / 1e9 <= timeout_s and (now_ns - arrival_ns) / 1e9 <= timeout_s + self.wall_margin_s
