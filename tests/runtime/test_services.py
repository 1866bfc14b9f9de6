"""Every service as a real process: --help, liveliness, health, clean SIGTERM."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from kagami.protocol import ServiceHealth
from kagami.runtime.registry import service_names
from kagami.runtime.registry import service as registered
from support.harness import ServiceProcess, TestBus


@pytest.mark.parametrize("service", service_names())
def test_help(service: str) -> None:
    out = subprocess.run([sys.executable, "-m", registered(service).module, "--help"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "--robot" in out.stdout and "--connect" in out.stdout


@pytest.mark.parametrize("service", service_names())
def test_lifecycle(bus: TestBus, service: str) -> None:
    health = bus.collect(f"health/{service}", ServiceHealth)
    proc = ServiceProcess(bus, service, module=registered(service).module)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.proc.poll() is None and not bus.alive.get(service):
            time.sleep(0.05)
        code = proc.proc.poll()
        assert code is None or bus.alive.get(service), f"{service} exited {code}:\n{proc.output()}"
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
