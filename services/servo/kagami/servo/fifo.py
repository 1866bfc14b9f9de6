"""Jitter FIFO between the reference stream and the 200 Hz servo tick (paper Section II-B).

References arrive over the network with arrival jitter; the servo consumes exactly one per tick.
The FIFO is primed to ``depth`` entries before it releases any (``depth`` ticks of added latency
absorb up to that much jitter), then releases the oldest entry each tick. When it runs dry the
last released entry is repeated (an *underrun*, counted) and the FIFO re-primes; when it holds more
than ``capacity`` entries the oldest are dropped (an *overflow*, counted). After each release at
most ``depth`` entries stay queued: a burst of arrivals would otherwise leave the level (and the
latency) raised for good, since one entry arrives and one leaves per tick; the surplus oldest
entries are skipped (*drained*, counted), so the FIFO adds at most ``depth + 1`` ticks of latency.
Entries older than the last accepted one from the same source (by sequence number and stamp) are
rejected as out of order — unless the last accepted one from that source arrived more than
``resync_ns`` ago (one far-future entry must not lock a source out for good: the servo has halted
on the stale stream by then, and the stream re-synchronises). Thread safe: pushes come from network threads, pops from the loop.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass
class FifoCounters:
    pushed: int = 0
    popped: int = 0
    underruns: int = 0
    overflows: int = 0
    out_of_order: int = 0
    drained: int = 0


class JitterFifo(Generic[T]):
    """Bounded FIFO that releases one entry per tick after priming to ``depth``."""

    def __init__(self, depth: int = 2, capacity: int = 8, resync_ns: int | None = None) -> None:
        if depth < 1 or capacity < depth:
            raise ValueError(f"need 1 <= depth <= capacity, got depth={depth} capacity={capacity}")
        self.depth = depth
        self.capacity = capacity
        self.resync_ns = resync_ns
        self.counters = FifoCounters()
        self._items: deque[T] = deque()
        self._lock = threading.Lock()
        self._primed = False
        self._last: T | None = None
        self._last_id: dict[str, tuple[int, int, int]] = {}
        self._last_arrival_ns: int | None = None

    def push(self, item: T, *, source: str, seq: int, stamp_ns: int, arrival_ns: int) -> bool:
        """Add an entry; returns False (and counts) when it is out of order for its source.

        A lower sequence number with a newer stamp is a restarted publisher and is accepted.
        """
        with self._lock:
            prev = self._last_id.get(source)
            if prev is not None and seq <= prev[0] and stamp_ns <= prev[1] and \
                    (self.resync_ns is None or arrival_ns - prev[2] <= self.resync_ns):
                self.counters.out_of_order += 1
                return False
            self._last_id[source] = (seq, stamp_ns, arrival_ns)
            self._items.append(item)
            self.counters.pushed += 1
            self._last_arrival_ns = arrival_ns
            while len(self._items) > self.capacity:
                self._items.popleft()
                self.counters.overflows += 1
            return True

    def pop(self) -> T | None:
        """The entry for this tick: the oldest once primed, else the last one (None before any)."""
        with self._lock:
            if not self._primed and len(self._items) >= self.depth:
                self._primed = True
            if self._primed:
                if self._items:
                    self._last = self._items.popleft()
                    self.counters.popped += 1
                    while len(self._items) > self.depth:  # keep the latency at most depth + 1 ticks
                        self._items.popleft()
                        self.counters.drained += 1
                    return self._last
                self._primed = False
                self.counters.underruns += 1
            return self._last

    def last_arrival_ns(self) -> int | None:
        with self._lock:
            return self._last_arrival_ns

    def clear(self) -> None:
        """Drop queued entries and the held one (e.g. after a halt); counters are kept."""
        with self._lock:
            self._items.clear()
            self._primed = False
            self._last = None

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)
