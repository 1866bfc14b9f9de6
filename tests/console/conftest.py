"""Fixtures of the console tests: start the console on the test bus and read its URL."""

from __future__ import annotations

import re
import time
from collections.abc import Callable

import pytest

from support.harness import ServiceProcess, free_port

URL = re.compile(r"Kagami console: open (http://\S+)")


def console_url(proc: ServiceProcess, timeout: float = 60.0) -> str:
    """The URL the console printed (viser may have picked another port than asked)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = URL.search(proc.output())
        if m:
            return m.group(1)
        if proc.proc.poll() is not None:
            break
        time.sleep(0.2)
    raise TimeoutError(f"console printed no URL (exit code {proc.proc.poll()}); output:\n{proc.output()}")


@pytest.fixture
def start_console(start_service) -> Callable[..., tuple[ServiceProcess, str]]:
    """``proc, url = start_console("--profile", "none")``: the console on a free port of the bus."""

    def start(*args: str) -> tuple[ServiceProcess, str]:
        proc = start_service("console", "--port", str(free_port()), *args, timeout=90)
        return proc, console_url(proc)

    return start
