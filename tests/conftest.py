"""Shared pytest fixtures: the contract-test harness (real Zenoh on loopback, real processes)."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

# Offscreen rendering in-process (the simulated depth camera's tests): MuJoCo picks its OpenGL backend
# once, when first imported, and any test module may import it first; headless, only EGL works.
os.environ.setdefault("MUJOCO_GL", "egl")
# The servo's latch file (e-stop/stop kept across restarts): never the user's own state dir, nor one
# shared with another test run on this machine (a servo started by `kagami up` in a test reads it);
# each test bus sets its own (support.harness.TestBus.state_dir).
if "KAGAMI_SERVO_STATE_DIR" not in os.environ:
    os.environ["KAGAMI_SERVO_STATE_DIR"] = _STATE_DIR = tempfile.mkdtemp(prefix="kagami-test-state-")
    atexit.register(shutil.rmtree, _STATE_DIR, ignore_errors=True)

from support.harness import ServiceProcess, TestBus

REPO = Path(__file__).resolve().parents[1]
ARTIFACTS = REPO / "artifacts"


@pytest.fixture
def bus() -> Iterator[TestBus]:
    """A real Zenoh session of the test's own, listening on a random loopback port."""
    b = TestBus()
    try:
        yield b
    finally:
        b.close()


@pytest.fixture
def start_service(bus: TestBus) -> Iterator:
    """Factory: ``start_service("sync", "--rate-hz", "100")`` starts ``python -m kagami.sync`` on the
    bus, waits for its liveliness token and returns the ServiceProcess; all are killed at teardown."""
    procs: list[ServiceProcess] = []

    def start(service: str, *args: str, env: dict[str, str] | None = None, wait: bool = True,
              timeout: float = 30.0, **kw) -> ServiceProcess:
        p = ServiceProcess(bus, service, args, env=env, **kw)
        procs.append(p)
        if wait:
            p.wait_alive(timeout)
        return p

    try:
        yield start
    finally:
        for p in procs:
            p.stop()


@pytest.fixture
def artifacts_dir() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS
