"""Fixed-rate loop on absolute deadlines, with jitter, compute-time and deadline-miss statistics.

Tick k is due at ``t0 + k * period`` (never ``sleep(period)`` after the work, which drifts). A
tick that starts after its deadline plus the period is a *miss*; missed slots are skipped (the
loop re-aligns to the grid) rather than bursting to catch up. Sleeping is coarse ``sleep`` then
a short spin, which holds sub-millisecond jitter on an idle core.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from kagami.protocol import LoopStats

SPIN_S = 0.0005
"""Final stretch before a deadline spent spinning instead of sleeping."""


@dataclass
class LoopTimer:
    """Statistics of a rate loop over a sliding window (pure bookkeeping; testable alone)."""

    rate_hz: float
    window: int = 2000

    def __post_init__(self) -> None:
        self.period_ns = int(round(1e9 / self.rate_hz))
        self.ticks = 0
        self.missed = 0
        self._periods: deque[float] = deque(maxlen=self.window)
        self._lateness: deque[float] = deque(maxlen=self.window)
        self._compute: deque[float] = deque(maxlen=self.window)
        self._last_start: int | None = None

    def record(self, deadline_ns: int, start_ns: int, end_ns: int) -> None:
        """Record one tick that was due at ``deadline_ns``, started and ended at the given times."""
        self.ticks += 1
        if self._last_start is not None:
            self._periods.append((start_ns - self._last_start) / 1e6)
        self._last_start = start_ns
        self._lateness.append((start_ns - deadline_ns) / 1e6)
        self._compute.append((end_ns - start_ns) / 1e6)

    def record_miss(self, slots: int) -> None:
        self.missed += slots

    def stats(self) -> LoopStats:
        """Statistics of the window; safe to call from another thread while the loop records."""
        def pct(values: np.ndarray, q: float) -> float:
            return float(np.percentile(values, q)) if values.size else 0.0
        periods = np.array(tuple(self._periods), dtype=float)  # tuple(): one C-level copy, no mutation race
        compute = np.array(tuple(self._compute), dtype=float)
        period_ms = self.period_ns / 1e6
        jitter = np.abs(periods - period_ms)
        return LoopStats(
            rate_hz=self.rate_hz, ticks=self.ticks, missed=self.missed,
            period_ms_p50=pct(periods, 50) if periods.size else period_ms,
            jitter_ms_p50=pct(jitter, 50), jitter_ms_p99=pct(jitter, 99),
            compute_ms_p50=pct(compute, 50), compute_ms_p99=pct(compute, 99),
        )

    def jitter_samples_ms(self) -> np.ndarray:
        """|period - nominal| of every tick in the window (for benchmarks)."""
        return np.abs(np.array(tuple(self._periods), dtype=float) - self.period_ns / 1e6)


def sleep_until(deadline_ns: int, stop: threading.Event | None = None) -> bool:
    """Sleep until the monotonic clock reaches ``deadline_ns``. Returns False if ``stop`` was set."""
    while True:
        remaining = (deadline_ns - time.monotonic_ns()) / 1e9
        if remaining <= 0:
            return True
        if stop is not None and stop.is_set():
            return False
        if remaining > SPIN_S:
            if stop is not None:
                if stop.wait(remaining - SPIN_S):
                    return False
            else:
                time.sleep(remaining - SPIN_S)


class RateLoop:
    """Call ``tick(now_ns)`` at ``rate_hz`` on absolute deadlines until ``stop`` is set."""

    def __init__(self, rate_hz: float, tick: Callable[[int], None], stop: threading.Event,
                 *, name: str = "loop", on_error: Callable[[BaseException], None] | None = None) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate must be positive, got {rate_hz}")
        self.timer = LoopTimer(rate_hz)
        self._tick = tick
        self._stop = stop
        self._on_error = on_error
        self.name = name
        self._thread: threading.Thread | None = None

    def run(self) -> None:
        """Run in the calling thread until stopped."""
        period = self.timer.period_ns
        deadline = time.monotonic_ns()
        while not self._stop.is_set():
            if not sleep_until(deadline, self._stop):
                break
            start = time.monotonic_ns()
            late_slots = (start - deadline) // period
            if late_slots >= 1:  # woke up more than a full period late: those slots are lost
                self.timer.record_miss(int(late_slots))
                deadline += late_slots * period
            try:
                self._tick(start)
            except Exception as exc:  # noqa: BLE001 - a tick error must not kill the loop
                if self._on_error is None:
                    raise
                self._on_error(exc)
            end = time.monotonic_ns()
            self.timer.record(deadline, start, end)
            deadline += period
            if end > deadline:  # overran into the next slot(s)
                over = (end - deadline) // period + 1
                self.timer.record_miss(int(over))
                deadline += over * period

    def start(self) -> threading.Thread:
        """Run in a daemon thread."""
        self._thread = threading.Thread(target=self.run, name=self.name, daemon=True)
        self._thread.start()
        return self._thread

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)
