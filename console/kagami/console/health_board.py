"""Which services are alive (liveliness tokens) and what their ServiceHealth says.

Pure bookkeeping: the service feeds liveliness changes and ServiceHealth messages with the
receive time; :meth:`HealthBoard.rows` gives one row per service for the services panel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from kagami.protocol import ServiceHealth

from .rates import RateCheck, check

STACK_SERVICES: tuple[str, ...] = ("perception", "speech", "sync", "retarget", "servo", "sim", "console")
"""Services of the stack, listed even before they appear (so a missing one is visible)."""

HEALTH_STALE_S = 3.5
"""ServiceHealth comes at 1 Hz: an alive service silent for longer than this is ``stale``."""


@dataclass(frozen=True)
class ServiceRow:
    """One line of the services panel."""

    service: str
    alive: bool
    state: str
    """starting | ok | degraded | error (from health), ``stale``, ``no health`` or ``down``."""
    uptime_s: float | None
    rates_in: tuple[RateCheck, ...]
    rates_out: tuple[RateCheck, ...]
    errors: int
    """Sum of every counter whose name contains ``error`` or ``miss`` (totals, not per key)."""
    error_detail: tuple[tuple[str, int], ...]
    message: str


def error_counters(counters: dict[str, int]) -> dict[str, int]:
    """Error-like counters (``*error*``, ``*miss*``, ``*invalid*``, ...), per-key breakdowns (``name:key``) excluded."""
    words = ("error", "miss", "invalid", "stale", "unknown", "out_of_order")
    return {k: v for k, v in counters.items() if ":" not in k and any(w in k for w in words)}


@dataclass
class _Entry:
    alive: bool = False
    seen_alive: bool = False
    health: ServiceHealth | None = None
    health_at: float = 0.0


@dataclass
class HealthBoard:
    """Liveliness plus latest ServiceHealth per service id."""

    listed: tuple[str, ...] = STACK_SERVICES
    hide_prefixes: tuple[str, ...] = ("test-",)
    _entries: dict[str, _Entry] = field(default_factory=dict)

    def _entry(self, service: str) -> _Entry:
        return self._entries.setdefault(service, _Entry())

    def set_alive(self, service: str, alive: bool) -> None:
        entry = self._entry(service)
        entry.alive = alive
        entry.seen_alive = entry.seen_alive or alive

    def on_health(self, health: ServiceHealth, now: float) -> None:
        entry = self._entry(health.service)
        entry.health = health
        entry.health_at = now

    def alive(self, service: str) -> bool:
        entry = self._entries.get(service)
        return entry is not None and entry.alive

    def gone(self, service: str) -> bool:
        """True when the service's liveliness token was seen and has vanished."""
        entry = self._entries.get(service)
        return entry is not None and entry.seen_alive and not entry.alive

    def services(self) -> list[str]:
        extra = sorted(s for s in self._entries if s not in self.listed
                       and not s.startswith(self.hide_prefixes))
        return [*self.listed, *extra]

    def row(self, service: str, now: float) -> ServiceRow:
        entry = self._entries.get(service, _Entry())
        h = entry.health
        if not entry.alive:
            state = "down"
        elif h is None:
            state = "no health"
        elif now - entry.health_at > HEALTH_STALE_S:
            state = "stale"
        else:
            state = h.state
        fresh = h is not None and entry.alive
        errs = error_counters(h.counters) if h is not None else {}
        return ServiceRow(
            service=service, alive=entry.alive, state=state,
            uptime_s=h.uptime_s if fresh else None,
            rates_in=tuple(check(k, v) for k, v in sorted(h.rates_in.items())) if fresh else (),
            rates_out=tuple(check(k, v) for k, v in sorted(h.rates_out.items())) if fresh else (),
            errors=sum(errs.values()), error_detail=tuple(sorted(errs.items())),
            message=h.message if h is not None else "")

    def rows(self, now: float) -> list[ServiceRow]:
        return [self.row(s, now) for s in self.services()]
