"""The operator's part in a fault test: resume the servo until it tracks again."""

from __future__ import annotations

import time
from collections.abc import Callable

from kagami.protocol import ServoStatus

from .harness import Collector


def back_to_tracking(status: Collector[ServoStatus], resume: Callable[[], None], timeout: float = 60.0) -> None:
    """Call ``resume`` every 3 s until the servo's newest status is ``tracking`` (TimeoutError, with the
    last reason, after ``timeout``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            status.wait_for(lambda m: m.mode == "tracking", 3.0)
            if status.messages[-1].mode == "tracking":
                return
        except TimeoutError:
            pass
        resume()
    last = status.messages[-1].reason if status.messages else "no status"
    raise TimeoutError(f"servo not tracking again within {timeout} s: {last}")


def steady_tracking(status: Collector[ServoStatus], resume: Callable[[], None], seconds: float = 0.5,
                    timeout: float = 60.0) -> None:
    """Back to tracking and staying there for ``seconds`` (every status of that window ``tracking``),
    so a fault injected next is what makes the servo leave it (not a hiccup just before)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        back_to_tracking(status, resume, max(1.0, deadline - time.monotonic()))
        status.clear()
        time.sleep(seconds)
        window = list(status.messages)
        if window and all(m.mode == "tracking" for m in window):
            return
    raise TimeoutError(f"servo not tracking steadily for {seconds} s within {timeout} s")
