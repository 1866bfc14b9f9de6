"""Thread-safe counters and message-rate meters that feed ServiceHealth."""

from __future__ import annotations

import threading
import time
from collections import defaultdict, deque


class RateMeter:
    """Messages per second over a sliding window of arrival times."""

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = window_s
        self._times: deque[float] = deque()
        self.total = 0
        self._lock = threading.Lock()

    def mark(self, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        with self._lock:
            self._times.append(now)
            self.total += 1
            self._trim(now)

    def _trim(self, now: float) -> None:
        cutoff = now - self.window_s
        while self._times and self._times[0] < cutoff:
            self._times.popleft()

    def rate(self, now: float | None = None) -> float:
        now = time.monotonic() if now is None else now
        with self._lock:
            self._trim(now)
            return len(self._times) / self.window_s


class Metrics:
    """Named counters plus per-key input/output rate meters of one service."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._counters: dict[str, int] = defaultdict(int)
        self.rates_in: dict[str, RateMeter] = defaultdict(RateMeter)
        self.rates_out: dict[str, RateMeter] = defaultdict(RateMeter)

    def count(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._counters[name] += n

    def get(self, name: str) -> int:
        with self._lock:
            return self._counters.get(name, 0)

    def counters(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counters)

    def mark_in(self, key: str) -> None:
        self.rates_in[key].mark()

    def mark_out(self, key: str) -> None:
        self.rates_out[key].mark()

    def snapshot_rates(self) -> tuple[dict[str, float], dict[str, float]]:
        return ({k: m.rate() for k, m in list(self.rates_in.items())},
                {k: m.rate() for k, m in list(self.rates_out.items())})
