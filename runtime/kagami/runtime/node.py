"""A service's connection to the Kagami network: typed publishers and subscribers, liveliness,
ServiceHealth at a fixed rate, rate loops, and clean shutdown. Holds no domain logic.

Every message travels in the encoding its type calls for: JSON, or the binary encoding for a
message that carries a blob (``DepthImage``); the protocol codec picks it by type for the
publisher's declared encoding, for :meth:`Publisher.put` and for decoding on subscribe, so a
service never chooses. Subscriber callbacks run on Zenoh's threads. A payload that fails to decode is counted
(``decode_errors`` and ``decode_errors:<suffix>``) and logged at most once a second per key; an
exception raised by a handler is counted (``handler_errors``) and logged; neither kills the service.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

import zenoh

from kagami.protocol import (DecodeError, Header, LoopStats, Message, ServiceHealth, Trace, alive_key,
                             alive_prefix, decode, encode, encoding_string, key, topic_for_key)

from .config import CommonConfig
from .loop import RateLoop
from .metrics import Metrics
from .session import open_session

M = TypeVar("M", bound=Message)


def new_header(source: str, seq: int, origin: Trace | None = None) -> Header:
    """A header stamped now (monotonic and wall clock)."""
    return Header(source=source, seq=seq, stamp_ns=time.monotonic_ns(), wall_ns=time.time_ns(), origin=origin)


class Publisher(Generic[M]):
    """Publishes one message type on one key; stamps headers with its own sequence numbers."""

    def __init__(self, node: Node, suffix: str, message_type: type[M], *, express: bool = True,
                 priority: zenoh.Priority | None = None, reliable: bool = True) -> None:
        self.node = node
        self.suffix = suffix
        self.key = key(node.robot, suffix)
        self.message_type = message_type
        # a command key (e-stop, utterance, gripper, push) is never dropped: the put blocks on a
        # congested link and goes ahead of the streams; a stream drops instead (protocol ``Delivery``)
        command = topic_for_key(self.key).delivery == "command"
        self._pub = node.session.declare_publisher(
            self.key, encoding=zenoh.Encoding(encoding_string(message_type)),
            congestion_control=zenoh.CongestionControl.BLOCK if command else zenoh.CongestionControl.DROP,
            express=express, priority=priority or (zenoh.Priority.INTERACTIVE_HIGH if command else zenoh.Priority.DATA),
            reliability=zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT)

    def header(self, origin: Trace | None = None) -> Header:
        """Next header (origin: the newest upstream input's trace). Sequence numbers are counted per
        service, across all its publishers, so ``(source, seq)`` names one message."""
        return new_header(self.node.service_id, self.node.next_seq(), origin)

    def put(self, message: M) -> None:
        if not isinstance(message, self.message_type):
            raise TypeError(f"{self.key} carries {self.message_type.__name__}, not {type(message).__name__}")
        self._pub.put(encode(message))
        self.node.metrics.mark_out(self.suffix)

    def matched(self) -> bool:
        """True when at least one subscriber matches this key."""
        return bool(self._pub.matching_status.matching)

    def wait_matched(self, timeout: float) -> bool:
        """Wait until a subscriber matches (a put before that is lost)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.matched():
                return True
            time.sleep(0.01)
        return self.matched()

    def undeclare(self) -> None:
        self._pub.undeclare()


class Node:
    """Everything one service process needs to talk to the others."""

    def __init__(self, service: str, common: CommonConfig, *, log: logging.Logger | None = None,
                 announce: bool = True, principal: str | None = None) -> None:
        """``announce=False`` (command-line tools): no liveliness token and no health.
        ``principal``: the access-control identity it joins as (default: ``service``; ``--user`` wins).

        The liveliness token is declared by :meth:`run` (or :meth:`go_live`), after the service's
        set-up succeeded: a token on the bus means the service is up and serving.
        """
        self.service = service
        self.service_id = common.service_id or service
        self.robot = common.robot
        self.common = common
        self.log = log or logging.getLogger(f"kagami.{service}")
        self.metrics = Metrics()
        self.stop = threading.Event()
        self.started = time.monotonic()
        self.state = "starting"
        self.message = ""
        self.loops: list[RateLoop] = []
        self._seq = 0
        self._seq_lock = threading.Lock()
        self._declared: list[object] = []
        self._last_error_log: dict[str, float] = {}
        self._health_extra: list[Callable[[], dict[str, int]]] = []
        self.session = open_session(common.zenoh, service, principal)
        self.announce = announce
        self._token: object | None = None
        self._health = Publisher(self, f"health/{self.service_id}", ServiceHealth, express=False)
        self._declared.append(self._health)

    # -------------------------------------------------------------- publish / subscribe
    def next_seq(self) -> int:
        """The next header sequence number of this service (shared by all its publishers)."""
        with self._seq_lock:
            seq = self._seq
            self._seq += 1
        return seq

    def publisher(self, suffix: str, message_type: type[M], **kw: object) -> Publisher[M]:
        pub = Publisher(self, suffix, message_type, **kw)  # type: ignore[arg-type]
        self._declared.append(pub)
        return pub

    def subscribe(self, suffix: str, message_type: type[M], handler: Callable[[M], None]) -> None:
        """Call ``handler(message)`` for every valid message on ``kagami/<robot>/<suffix>``."""
        full = key(self.robot, suffix)

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            self.metrics.mark_in(suffix)
            try:
                msg = decode(sample.payload.to_bytes(), message_type, key=str(sample.key_expr),
                             encoding=str(sample.encoding))
            except DecodeError as exc:
                self.count_error("decode_errors", suffix, exc)
                return
            try:
                handler(msg)
            except Exception as exc:  # noqa: BLE001 - a bad message must not kill the service
                self.count_error("handler_errors", suffix, exc, exc_info=True)

        self._declared.append(self.session.declare_subscriber(full, on_sample))

    def watch_alive(self, on_change: Callable[[str, bool], None]) -> None:
        """Call ``on_change(service_id, alive)`` as liveliness tokens of the robot appear/vanish."""

        def on_sample(sample: zenoh.Sample) -> None:
            service = str(sample.key_expr).rsplit("/", 1)[-1]
            on_change(service, sample.kind == zenoh.SampleKind.PUT)

        self._declared.append(self.session.liveliness().declare_subscriber(alive_prefix(self.robot), on_sample,
                                                                          history=True))

    def count_error(self, counter: str, suffix: str, exc: BaseException, *, exc_info: bool = False) -> None:
        """Count an error (total and per key) and log it at most once a second per key."""
        self.metrics.count(counter)
        self.metrics.count(f"{counter}:{suffix}")
        now = time.monotonic()
        tag = f"{counter}:{suffix}"
        if now - self._last_error_log.get(tag, 0.0) >= 1.0:
            self._last_error_log[tag] = now
            self.log.warning(f"{counter.replace('_', ' ')}: {exc}", extra={"key": suffix, "total": self.metrics.get(tag)},
                             exc_info=exc_info)

    # -------------------------------------------------------------- loops and health
    def rate_loop(self, rate_hz: float, tick: Callable[[int], None], name: str = "loop") -> RateLoop:
        """Register a fixed-rate loop (absolute deadlines), started by :meth:`run`."""
        loop = RateLoop(rate_hz, tick, self.stop, name=name,
                        on_error=lambda exc: self.count_error("tick_errors", name, exc, exc_info=True))
        self.loops.append(loop)
        return loop

    def add_counters(self, source: Callable[[], dict[str, int]]) -> None:
        """Extra counters (from the service's pure core) merged into every ServiceHealth."""
        self._health_extra.append(source)

    def health(self) -> ServiceHealth:
        rates_in, rates_out = self.metrics.snapshot_rates()
        rates_out.pop(f"health/{self.service_id}", None)
        counters = self.metrics.counters()
        for source in self._health_extra:
            counters.update(source())
        loop: LoopStats | None = self.loops[0].timer.stats() if self.loops else None
        if loop is not None:
            counters["deadline_misses"] = loop.missed
        return ServiceHealth(header=self._health.header(), service=self.service_id, state=self.state,  # type: ignore[arg-type]
                             uptime_s=time.monotonic() - self.started, rates_in=rates_in, rates_out=rates_out,
                             counters=counters, loop=loop, message=self.message)

    def _health_loop(self) -> None:
        period = 1.0 / self.common.health_hz
        while not self.stop.wait(period):
            try:
                self._health.put(self.health())
            except Exception as exc:  # noqa: BLE001
                self.count_error("health_errors", "health", exc)

    def go_live(self) -> None:
        """Declare the liveliness token ``@alive/<service>`` (once set-up is complete)."""
        if self.announce and self._token is None:
            self._token = self.session.liveliness().declare_token(alive_key(self.robot, self.service_id))

    def run(self) -> None:
        """Start loops and health, declare liveliness, mark the service ok, block until :attr:`stop`."""
        for loop in self.loops:
            loop.start()
        self.go_live()
        threading.Thread(target=self._health_loop, name="health", daemon=True).start()
        if self.state == "starting":
            self.state = "ok"
        self._health.put(self.health())
        self.log.info("running", extra={"robot": self.robot, "id": self.service_id})
        # a timed wait: a signal taken by one of Zenoh's threads runs its Python handler only when
        # the main thread wakes up
        while not self.stop.wait(0.25):
            pass

    def close(self) -> None:
        """Stop loops, undeclare everything, close the session (idempotent)."""
        self.stop.set()
        for loop in self.loops:
            loop.join(timeout=2.0)
        if self.session.is_closed():
            return
        for entity in reversed(self._declared):
            try:
                entity.undeclare()  # type: ignore[attr-defined]
            except Exception:  # noqa: BLE001 - already gone
                pass
        if self._token is not None:
            try:
                self._token.undeclare()  # type: ignore[attr-defined]
            except Exception:  # noqa: BLE001
                pass
        self.session.close()

    def __enter__(self) -> Node:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
