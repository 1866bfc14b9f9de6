"""Everything the console knows, fed from the network and read by the render loops.

Handlers run on Zenoh's threads; the render loop reads a consistent :class:`Snapshot`. Stale or
out-of-order messages (sequence number not newer than the last from the same source) are counted
and dropped, so a late joint state never moves the displayed robot backwards.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass, field

from kagami.protocol import (BodyKeypoints, Header, JointReference, JointState, RetargetStatus, ServiceHealth,
                             ServoStatus, SpeechCommand, TaskFrame)

from .health_board import HealthBoard
from .history import CommandHistory, Entry
from .latency import origin_latency_ms
from .series import RollingSeries


@dataclass(frozen=True)
class Stamped:
    """A message and the console's monotonic receive time (seconds)."""

    msg: object
    at: float


@dataclass(frozen=True)
class Snapshot:
    now: float
    state: Stamped | None
    reference: Stamped | None
    keypoints: Stamped | None
    frame: Stamped | None
    retarget: Stamped | None
    servo: Stamped | None
    servo_alive: bool
    estop_sent_at: float | None
    history: tuple[Entry, ...]
    version: dict[str, int]
    """Per stream, how many messages were accepted so far (tells a renderer what changed)."""


@dataclass
class ConsoleState:
    reply_timeout_s: float = 3.0
    lock: threading.Lock = field(default_factory=threading.Lock)
    board: HealthBoard = field(default_factory=HealthBoard)
    history: CommandHistory = field(default_factory=CommandHistory)
    tracking: RollingSeries = field(default_factory=lambda: RollingSeries(("tracking_error_max",)))
    jitter: RollingSeries = field(default_factory=lambda: RollingSeries(("jitter_p50_ms", "jitter_p99_ms")))
    latency_reference: RollingSeries = field(default_factory=lambda: RollingSeries(("keypoints_to_reference_ms",)))
    latency_state: RollingSeries = field(default_factory=lambda: RollingSeries(("keypoints_to_state_ms",)))
    last_latency: dict[str, tuple[float, float]] = field(default_factory=dict)
    """stream -> (receive time, latency ms) of the newest message with an origin."""
    counters: Counter = field(default_factory=Counter)
    _latest: dict[str, Stamped] = field(default_factory=dict)
    _last_seq: dict[tuple[str, str], int] = field(default_factory=dict)
    _version: Counter = field(default_factory=Counter)
    estop_sent_at: float | None = None

    def __post_init__(self) -> None:
        self.history.reply_timeout_s = self.reply_timeout_s

    # ---------------------------------------------------------------- intake
    def _fresh(self, stream: str, header: Header) -> bool:
        """False (and counted) when the header is not newer than the last one from its source."""
        k = (stream, header.source)
        last = self._last_seq.get(k)
        if last is not None and header.seq <= last:
            if header.seq < last - 1000:  # the source restarted: accept and resync
                self._last_seq[k] = header.seq
                return True
            self.counters[f"out_of_order:{stream}"] += 1
            self.counters["out_of_order"] += 1
            return False
        self._last_seq[k] = header.seq
        return True

    def _store(self, stream: str, msg: object, header: Header, now: float | None) -> bool:
        t = time.monotonic() if now is None else now
        with self.lock:
            if not self._fresh(stream, header):
                return False
            self._latest[stream] = Stamped(msg, t)
            self._version[stream] += 1
            return True

    def _latency(self, stream: str, header: Header, now: float | None) -> None:
        ms = origin_latency_ms(header, time.monotonic_ns(), time.time_ns())
        if ms is not None:
            with self.lock:
                self.last_latency[stream] = (time.monotonic() if now is None else now, ms)

    def sample_latency(self, now: float, max_age_s: float = 1.0) -> None:
        """Add the newest latency of each stream, when recent, to its plot series."""
        with self.lock:
            for stream, series in (("reference", self.latency_reference), ("state", self.latency_state)):
                at, ms = self.last_latency.get(stream, (-1e9, 0.0))
                if now - at <= max_age_s:
                    series.add(now, ms)

    def on_state(self, msg: JointState, now: float | None = None) -> None:
        if self._store("state", msg, msg.header, now):
            self._latency("state", msg.header, now)

    def on_reference(self, msg: JointReference, now: float | None = None) -> None:
        if self._store("reference", msg, msg.header, now):
            self._latency("reference", msg.header, now)

    def on_keypoints(self, msg: BodyKeypoints, now: float | None = None) -> None:
        self._store("keypoints", msg, msg.header, now)

    def on_frame(self, msg: TaskFrame, now: float | None = None) -> None:
        self._store("frame", msg, msg.header, now)

    def on_retarget(self, msg: RetargetStatus, now: float | None = None) -> None:
        self._store("retarget", msg, msg.header, now)

    def on_servo(self, msg: ServoStatus, now: float | None = None) -> None:
        t = time.monotonic() if now is None else now
        if not self._store("servo", msg, msg.header, t):
            return
        with self.lock:
            if msg.mode == "estop":
                self.estop_sent_at = None
            self.tracking.add(t, msg.tracking_error_max)
            if msg.loop is not None:
                self.jitter.add(t, msg.loop.jitter_ms_p50, msg.loop.jitter_ms_p99)

    def on_speech(self, msg: SpeechCommand, now: float | None = None) -> None:
        t = time.monotonic() if now is None else now
        with self.lock:
            self.history.on_reply(msg, t)
            self._version["history"] += 1

    def on_health(self, msg: ServiceHealth, now: float | None = None) -> None:
        with self.lock:
            self.board.on_health(msg, time.monotonic() if now is None else now)

    def on_alive(self, service: str, alive: bool) -> None:
        with self.lock:
            self.board.set_alive(service, alive)

    # ---------------------------------------------------------------- operator actions
    def sent_utterance(self, text: str, header: Header, now: float | None = None) -> Entry:
        with self.lock:
            self._version["history"] += 1
            return self.history.add(text, time.monotonic() if now is None else now, header.trace())

    def sent_servo(self, action: str, now: float | None = None) -> None:
        with self.lock:
            if action == "estop":
                self.estop_sent_at = time.monotonic() if now is None else now
            elif action == "reset":
                self.estop_sent_at = None

    # ---------------------------------------------------------------- read side
    def snapshot(self, now: float | None = None) -> Snapshot:
        t = time.monotonic() if now is None else now
        with self.lock:
            self.history.expire(t)
            g = self._latest.get
            return Snapshot(now=t, state=g("state"), reference=g("reference"), keypoints=g("keypoints"),
                            frame=g("frame"), retarget=g("retarget"), servo=g("servo"),
                            servo_alive=not self.board.gone("servo"), estop_sent_at=self.estop_sent_at,
                            history=tuple(self.history.newest_first()), version=dict(self._version))

    def counter_values(self) -> dict[str, int]:
        with self.lock:
            return dict(self.counters)
