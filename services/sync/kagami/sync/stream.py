"""One buffered input stream (a thread-safe FIFO in the paper, Section II-A): ordering checks,
clock mapping, a bounded time-sorted buffer and staleness.

A sample is dropped and counted when it is a duplicate, out of order, or already older than the
stream timeout on arrival. A publisher restart, or a sample after a silence longer than the
timeout, clears the buffer so the interpolant never bridges the gap. The stream is *valid* at
local time ``now`` while its newest sample is at most ``timeout`` old.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from .clock import ClockMapper, ClockMode
from .interpolate import Interpolated, Sample, interpolate
from .ordering import ACCEPTED, LastSeen, classify
from .predict import PredictSettings, predict


@dataclass(frozen=True)
class StreamSettings:
    name: str
    timeout_ns: int
    max_extrapolation_ns: int
    capacity: int = 32
    clock: ClockMode = "auto"
    clock_tolerance_ns: int = 5_000_000


class Stream:
    """Buffer of one input stream with its ordering and clock state and its counters."""

    def __init__(self, settings: StreamSettings) -> None:
        if settings.capacity < 2:
            raise ValueError("a stream buffer needs room for at least 2 samples")
        self.settings = settings
        self.clock = ClockMapper(settings.clock, settings.clock_tolerance_ns)
        self.buffer: deque[Sample] = deque(maxlen=settings.capacity)
        self.last: LastSeen | None = None
        self.counts: Counter[str] = Counter()

    def offer(self, source: str, seq: int, stamp_ns: int, wall_ns: int, recv_mono_ns: int, recv_wall_ns: int,
              names: tuple[str, ...], values: np.ndarray, weights: np.ndarray, tag: object = None) -> str:
        """Insert one sample; returns the verdict (first/new/restart, or why it was dropped)."""
        verdict = classify(self.last, source, seq, stamp_ns)
        if verdict not in ACCEPTED:
            self.counts[verdict] += 1
            return verdict
        if verdict == "restart":
            self.counts["restart"] += 1
            self.buffer.clear()
            self.clock.reset()
        self.last = LastSeen(source, seq, stamp_ns)
        t_local = self.clock.to_local(stamp_ns, wall_ns, recv_mono_ns, recv_wall_ns)
        if recv_mono_ns - t_local > self.settings.timeout_ns:
            self.counts["late"] += 1
            return "late"
        if self.buffer and t_local <= self.buffer[-1].t_ns:
            self.counts["out_of_order"] += 1
            return "out_of_order"
        if self.buffer and t_local - self.buffer[-1].t_ns > self.settings.timeout_ns:
            self.counts["resumed"] += 1
            self.buffer.clear()
        self.buffer.append(Sample(t_local, names, values, weights, tag))
        self.counts["accepted"] += 1
        return verdict

    def invalidate(self) -> None:
        """Drop the buffer (the source says its data is not valid, e.g. the face was lost)."""
        if self.buffer:
            self.counts["invalidated"] += 1
        self.buffer.clear()

    def valid(self, now_ns: int) -> bool:
        return bool(self.buffer) and now_ns - self.buffer[-1].t_ns <= self.settings.timeout_ns

    def at(self, target_ns: int, now_ns: int) -> Interpolated | None:
        """The interpolated stream at ``target_ns``, or None while it is empty or silent."""
        if not self.valid(now_ns):
            return None
        return interpolate(self.buffer, target_ns, self.settings.max_extrapolation_ns)

    def predicted(self, target_ns: int, now_ns: int, settings: PredictSettings, fallback_ns: int
                  ) -> Interpolated | None:
        """The stream predicted at ``target_ns`` (:func:`.predict.predict`), or interpolated at
        ``fallback_ns`` while it is too irregular to predict (counted in ``predict_fallbacks``);
        None while it is empty or silent."""
        if not self.valid(now_ns):
            return None
        if target_ns <= self.buffer[-1].t_ns:
            return interpolate(self.buffer, target_ns, self.settings.max_extrapolation_ns)
        out = predict(self.buffer, target_ns, settings, now_ns)
        if out is None:
            self.counts["predict_fallbacks"] += 1
            return interpolate(self.buffer, fallback_ns, self.settings.max_extrapolation_ns)
        self.counts["predicted"] += 1
        return out

    def counters(self) -> dict[str, int]:
        out = {f"{self.settings.name}_{k}": v for k, v in self.counts.items()}
        out[f"{self.settings.name}_future_stamps"] = self.clock.future_clamps
        out[f"{self.settings.name}_remote_clock"] = int(self.clock.remote)
        offset = self.clock.offset_ns
        if offset is not None:
            out[f"{self.settings.name}_clock_offset_us"] = int(offset // 1000)
        return out
