"""One operator in control at a time (pure; the service calls it from every button).

Every browser that passed the login (:mod:`kagami.console.gate`) may watch and may always press
the e-stop (and Stop, which only holds the posture). Every other command (resume, reset, hands,
typed commands, motion source, pushes) is accepted only from the browser in control. Nobody is in
control at start; a browser takes control explicitly (Take control), which takes it over from
whoever held it; the holder releases it or loses it by disconnecting. Each change is returned as
text for the audit trail.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

ALWAYS_ALLOWED = frozenset({"servo estop", "servo stop"})
"""Commands every logged-in browser may send, in control or not (the safe direction only)."""


@dataclass(frozen=True)
class Seat:
    """Who is in control: the browser's viser client id, its name and address, since when."""

    client: int
    name: str
    address: str
    since: float

    @property
    def who(self) -> str:
        return f"{self.name} (browser {self.client}, {self.address})"


class ControlDesk:
    """Thread-safe holder of the one control seat."""

    def __init__(self) -> None:
        self._seat: Seat | None = None
        self._lock = threading.Lock()

    @property
    def seat(self) -> Seat | None:
        with self._lock:
            return self._seat

    def take(self, client: int, name: str, address: str, now: float) -> str:
        """``client`` takes control (from whoever held it); the audit text."""
        name = " ".join(name.split())[:40] or f"browser {client}"
        with self._lock:
            before, self._seat = self._seat, Seat(client, name, address, now)
        if before is None:
            return f"{self._seat.who} took control"
        if before.client == client:
            return f"{self._seat.who} is in control (again)"
        return f"{self._seat.who} took control from {before.who}"

    def release(self, client: int, why: str = "released control") -> str | None:
        """``client`` gives control up (a button, or its disconnection); None when it held none."""
        with self._lock:
            if self._seat is None or self._seat.client != client:
                return None
            before, self._seat = self._seat, None
        return f"{before.who} {why}"

    def refusal(self, client: int | None, command: str) -> str | None:
        """Why ``client`` may not send ``command`` now, or None when it may."""
        if command in ALWAYS_ALLOWED:
            return None
        with self._lock:
            seat = self._seat
        if client is not None and seat is not None and seat.client == client:
            return None
        if seat is None:
            return f"refused: nobody is in control — press “Take control” first to send {command}"
        return f"refused: {seat.who} is in control — press “Take control” to take over"

    def name_of(self, client: int | None) -> str:
        """The operator name of ``client`` for the audit trail (``-`` when it is not in control)."""
        seat = self.seat
        return seat.name if seat is not None and client is not None and seat.client == client else "-"
