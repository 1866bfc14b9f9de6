"""Rolling time series for the live plots (tracking error, servo jitter, end-to-end latency)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class RollingSeries:
    """Samples ``(t, values...)`` of the last ``window_s`` seconds, several named channels sharing t."""

    channels: tuple[str, ...]
    window_s: float = 30.0
    max_samples: int = 2000
    _t: deque[float] = field(default_factory=deque)
    _v: deque[tuple[float, ...]] = field(default_factory=deque)

    def add(self, t: float, *values: float) -> None:
        if len(values) != len(self.channels):
            raise ValueError(f"{len(values)} values for channels {self.channels}")
        if self._t and t < self._t[-1]:
            return  # out of order: ignore
        self._t.append(t)
        self._v.append(tuple(float(v) for v in values))
        self._trim(t)

    def _trim(self, now: float) -> None:
        while self._t and (self._t[0] < now - self.window_s or len(self._t) > self.max_samples):
            self._t.popleft()
            self._v.popleft()

    def __len__(self) -> int:
        return len(self._t)

    def arrays(self, now: float | None = None) -> tuple[np.ndarray, ...]:
        """(t relative to ``now`` (≤ 0, seconds), channel arrays...) for uPlot."""
        if now is not None:
            self._trim(now)
        t = np.fromiter(self._t, float, len(self._t))
        v = np.array(self._v, dtype=float).reshape(len(self._t), len(self.channels))
        ref = now if now is not None else (t[-1] if len(t) else 0.0)
        return (t - ref, *(v[:, i] for i in range(len(self.channels))))

    def latest(self) -> tuple[float, ...] | None:
        return self._v[-1] if self._v else None
