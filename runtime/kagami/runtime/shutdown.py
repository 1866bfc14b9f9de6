"""Graceful shutdown: SIGINT/SIGTERM set one event that every loop and wait watches."""

from __future__ import annotations

import signal
import threading


def install_signal_handlers(stop: threading.Event) -> None:
    """Set ``stop`` on SIGINT or SIGTERM (a second signal exits at once)."""

    def handler(signum: int, _frame: object) -> None:
        if stop.is_set():
            raise SystemExit(128 + signum)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
