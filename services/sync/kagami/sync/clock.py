"""Mapping a source's time stamps into this process's monotonic clock (paper Section II-A: the
streams come from different processes, possibly different hosts).

Every header carries the source's monotonic stamp and its wall-clock stamp taken together.

* ``source``: trust the monotonic stamp as our own clock (same host: CLOCK_MONOTONIC is shared).
* ``receive``: ignore stamps, use the arrival time (robust, but adds transport jitter).
* ``offset``: measured offset. ``local = stamp + min over a window of (arrival - stamp)``: the
  fastest delivery seen is taken as zero latency. Works between hosts with unrelated clocks; its
  error is the minimum transport latency (tens of µs on a LAN) and it never maps a sample into
  the future.
* ``auto`` (default): ``source`` when the source runs on this host, detected because its
  (wall - monotonic) difference equals ours within a tolerance; otherwise ``offset``.

Whatever the mode, a mapped time later than the arrival time plus the tolerance is clamped to the
arrival time and counted (a clock that runs ahead must not make a sample look newer than it is).
"""

from __future__ import annotations

from collections import deque
from typing import Literal

ClockMode = Literal["auto", "source", "receive", "offset"]
CLOCK_MODES: tuple[str, ...] = ("auto", "source", "receive", "offset")


def same_host(stamp_ns: int, wall_ns: int, recv_mono_ns: int, recv_wall_ns: int, tolerance_ns: int) -> bool:
    """True when the source's wall-minus-monotonic offset equals ours within ``tolerance_ns``."""
    return abs((wall_ns - stamp_ns) - (recv_wall_ns - recv_mono_ns)) <= tolerance_ns


class ClockMapper:
    """Maps one stream's stamps into the local monotonic clock."""

    def __init__(self, mode: ClockMode = "auto", tolerance_ns: int = 5_000_000, window: int = 256) -> None:
        if mode not in CLOCK_MODES:
            raise ValueError(f"clock mode must be one of {', '.join(CLOCK_MODES)}, got {mode!r}")
        self.mode = mode
        self.tolerance_ns = tolerance_ns
        self._offsets: deque[int] = deque(maxlen=window)
        self.remote = False
        self.future_clamps = 0

    def reset(self) -> None:
        """Forget the measured offset (the source restarted: its clock may have changed)."""
        self._offsets.clear()

    @property
    def offset_ns(self) -> int | None:
        """Current measured offset (local - source), or None before any sample."""
        return min(self._offsets) if self._offsets else None

    def to_local(self, stamp_ns: int, wall_ns: int, recv_mono_ns: int, recv_wall_ns: int) -> int:
        """Local monotonic time of a sample stamped ``stamp_ns``/``wall_ns``, received now."""
        self._offsets.append(recv_mono_ns - stamp_ns)
        mode = self.mode
        if mode == "auto":
            self.remote = not same_host(stamp_ns, wall_ns, recv_mono_ns, recv_wall_ns, self.tolerance_ns)
            mode = "offset" if self.remote else "source"
        if mode == "receive":
            local = recv_mono_ns
        elif mode == "offset":
            local = stamp_ns + min(self._offsets)
        else:
            local = stamp_ns
        if local > recv_mono_ns + self.tolerance_ns:
            self.future_clamps += 1
            local = recv_mono_ns
        return local
