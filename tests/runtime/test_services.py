"""Every service as a real process: --help, liveliness, health, clean SIGTERM (or a clear
"not implemented yet" for a service whose issue has not landed)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from kagami.protocol import ServiceHealth
from kagami.runtime.config import LOCAL_SERVICES
from kagami.runtime.harness import ServiceProcess, TestBus
from kagami.runtime.service import EXIT_NOT_IMPLEMENTED


@pytest.mark.parametrize("service", LOCAL_SERVICES)
def test_help(service: str) -> None:
    out = subprocess.run([sys.executable, "-m", f"kagami.{service}", "--help"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "--robot" in out.stdout and "--connect" in out.stdout


@pytest.mark.parametrize("service", LOCAL_SERVICES)
def test_lifecycle(bus: TestBus, service: str) -> None:
    health = bus.collect(f"health/{service}", ServiceHealth)
    proc = ServiceProcess(bus, service)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.proc.poll() is None and not bus.alive.get(service):
            time.sleep(0.05)
        code = proc.proc.poll()
        if code is not None and not bus.alive.get(service):
            assert code == EXIT_NOT_IMPLEMENTED, f"{service} exited {code}:\n{proc.output()}"
            assert "not implemented yet" in proc.output()
            pytest.skip(f"{service}: not implemented yet (exits {EXIT_NOT_IMPLEMENTED} with a clear message)")
        bus.wait_alive(service, True, 30)
        h = health.wait_for(lambda m: m.service == service, timeout=15)
        assert h.state in ("starting", "ok", "degraded")
        t0 = time.monotonic()
        proc.signal(signal.SIGTERM)
        code = proc.proc.wait(15)
        assert code == 0, proc.output()
        assert time.monotonic() - t0 < 15
        bus.wait_alive(service, False, 10)
    finally:
        proc.stop()
