"""Contract-test harness: a real Zenoh bus on loopback and real service subprocesses.

``TestBus`` is a Zenoh peer session listening on a random loopback port with multicast off, so
tests never see another stack. ``ServiceProcess`` starts ``python -m kagami.<service>`` connected
only to that bus, waits for its liveliness token and always kills and reaps it.
The pytest fixtures ``bus`` and ``start_service`` (``tests/conftest.py``) wrap these.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Generic, TypeVar

import zenoh

from kagami.protocol import Message

from kagami.runtime import CommonConfig, Node, Publisher, ZenohConfig

M = TypeVar("M", bound=Message)


REPO_ROOT = Path(__file__).resolve().parents[2]
"""The source checkout."""


def shared_data(*parts: str) -> Path:
    """Path under ``../shared/data`` (or ``$KAGAMI_SHARED_DATA``); skips the test, saying why, when absent."""
    root = Path(os.environ.get("KAGAMI_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))
    path = root.joinpath(*parts)
    if not path.exists():
        import pytest

        pytest.skip(f"shared test data {'/'.join(parts)} not found under {root.name}/ "
                    "(real third-party data, not part of the repository)")
    return path


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far, s (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Collector(Generic[M]):
    """Every message received on one key, with waits that time out (never hang a test)."""

    def __init__(self) -> None:
        self.messages: list[M] = []
        self._cond = threading.Condition()

    def add(self, msg: M) -> None:
        with self._cond:
            self.messages.append(msg)
            self._cond.notify_all()

    def wait_for(self, predicate: Callable[[M], bool] = lambda m: True, timeout: float = 10.0) -> M:
        """First message (already received or arriving) satisfying ``predicate``."""
        deadline = time.monotonic() + timeout
        seen = 0
        with self._cond:
            while True:
                for msg in self.messages[seen:]:
                    if predicate(msg):
                        return msg
                seen = len(self.messages)
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no matching message within {timeout} s ({len(self.messages)} received)")
                self._cond.wait(left)

    def wait_count(self, n: int, timeout: float = 10.0) -> list[M]:
        deadline = time.monotonic() + timeout
        with self._cond:
            while len(self.messages) < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"{len(self.messages)} of {n} messages within {timeout} s")
                self._cond.wait(left)
            return list(self.messages)

    def clear(self) -> None:
        with self._cond:
            self.messages.clear()


class TestBus:
    """The test's own Zenoh session: publish a service's inputs, collect its outputs."""

    __test__ = False  # not a pytest test class

    def __init__(self, robot: str = "talos", *, router: str | None = None, credentials: str = "") -> None:
        """``router``: join a running stack as a Zenoh client of that router endpoint
        (``tcp/HOST:PORT``) instead of listening on a port of the test's own; ``credentials``: a
        ``kagami certs`` directory to log in with, as the ``operator`` principal."""
        self.port = 0 if router else free_port()
        self.endpoint = router or f"tcp/127.0.0.1:{self.port}"
        self.robot = robot
        zcfg = (ZenohConfig(mode="client", listen=(), connect=(router,), lease_ms=2000, credentials=credentials,
                            user="operator" if credentials else "") if router else
                ZenohConfig(mode="peer", listen=(self.endpoint,), connect=(), lease_ms=2000))
        common = CommonConfig(robot=robot, service_id=f"test-{uuid.uuid4().hex[:6]}", zenoh=zcfg)
        self.node = Node("test", common)
        self.alive: dict[str, bool] = {}
        self._alive_cond = threading.Condition()
        self.node.watch_alive(self._on_alive)
        self.node.go_live()
        self._state_dir = tempfile.TemporaryDirectory(prefix="kagami-state-")
        self.state_dir = Path(self._state_dir.name)
        """The servo's state directory for every service on this bus (a restarted servo finds its
        latch; no test sees another's, nor the user's own)."""

    def _on_alive(self, service: str, alive: bool) -> None:
        with self._alive_cond:
            self.alive[service] = alive
            self._alive_cond.notify_all()

    def wait_alive(self, service: str, alive: bool = True, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        with self._alive_cond:
            while self.alive.get(service, False) != alive:
                left = deadline - time.monotonic()
                if left <= 0:
                    state = "alive" if alive else "gone"
                    raise TimeoutError(f"service {service!r} not {state} within {timeout} s")
                self._alive_cond.wait(left)

    def publisher(self, suffix: str, message_type: type[M]) -> Publisher[M]:
        return self.node.publisher(suffix, message_type)

    def collect(self, suffix: str, message_type: type[M]) -> Collector[M]:
        col: Collector[M] = Collector()
        self.node.subscribe(suffix, message_type, col.add)
        return col

    def put_raw(self, suffix: str, payload: bytes, encoding: str | None = None) -> None:
        """Publish arbitrary bytes (malformed-input tests); blocks rather than drop on a congested
        link, so every sample reaches the subscriber (a fuzz test counts them)."""
        kw = {"encoding": encoding} if encoding else {}
        self.node.session.put(f"kagami/{self.robot}/{suffix}", payload,
                              congestion_control=zenoh.CongestionControl.BLOCK, **kw)

    def client_args(self) -> list[str]:
        """Flags that join a process to this bus (and only to it)."""
        return ["--robot", self.robot, "--connect", self.endpoint, "--listen", "tcp/127.0.0.1:0",
                "--lease-ms", "2000"]

    def close(self) -> None:
        self.node.close()
        self._state_dir.cleanup()


class ServiceProcess:
    """One real service subprocess on a :class:`TestBus`."""

    def __init__(self, bus: TestBus, service: str, args: Sequence[str] = (), *, env: dict[str, str] | None = None,
                 module: str | None = None, service_id: str | None = None, prefix: Sequence[str] = (),
                 bus_args: Sequence[str] | None = None) -> None:
        """``prefix``: a command that runs the service elsewhere (``ip netns exec NS``: another host);
        ``bus_args``: the flags joining it to the bus there (default: :meth:`TestBus.client_args`)."""
        self.bus = bus
        self.service = service
        self.service_id = service_id or service
        self._log = tempfile.TemporaryFile(mode="w+")
        joins = bus.client_args() if bus_args is None else list(bus_args)
        cmd = [*prefix, sys.executable, "-m", module or f"kagami.{service}", *joins, *args]
        if service_id:
            cmd += ["--service-id", service_id]
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", "KAGAMI_SERVO_STATE_DIR": str(bus.state_dir),
                    **(env or {})}
        self.cmd = cmd
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, env=full_env,
                                     start_new_session=True)

    def wait_alive(self, timeout: float = 30.0) -> ServiceProcess:
        try:
            self.bus.wait_alive(self.service_id, True, timeout)
        except TimeoutError:
            code = self.proc.poll()
            raise TimeoutError(f"{self.service} not alive within {timeout} s (exit code {code}); output:\n"
                               f"{self.output()}") from None
        return self

    def output(self) -> str:
        self._log.flush()
        self._log.seek(0)
        text = self._log.read()
        self._log.seek(0, os.SEEK_END)
        return text

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)

    def stop(self, timeout: float = 10.0) -> int:
        """SIGTERM, wait, SIGKILL if needed; returns the exit code (always reaps)."""
        if self.proc.poll() is None:
            self.signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.signal(signal.SIGKILL)
                self.proc.wait(5)
        return self.proc.returncode

    def kill(self) -> None:
        self.signal(signal.SIGKILL)
        self.proc.wait(5)


class CpuMeter:
    """CPU use of service processes over a window, % of one core: started at construction."""

    def __init__(self, procs: Sequence[ServiceProcess]) -> None:
        self.procs = list(procs)
        self.t0 = time.monotonic()
        self.cpu0 = {p.service: cpu_seconds(p.proc.pid) for p in self.procs}

    def percent(self) -> dict[str, float]:
        elapsed = time.monotonic() - self.t0
        return {p.service: (cpu_seconds(p.proc.pid) - self.cpu0[p.service]) / elapsed * 100 for p in self.procs}


def measure_window(procs: Sequence[ServiceProcess], seconds: float,
                   measuring: threading.Event) -> tuple[float, dict[str, float]]:
    """Set ``measuring`` for ``seconds`` (recorders keep what arrives meanwhile); the window's
    length, s, and each process's CPU use over it, % of one core (benchmarks)."""
    meter = CpuMeter(procs)
    t0 = time.monotonic()
    measuring.set()
    time.sleep(seconds)
    measuring.clear()
    return time.monotonic() - t0, meter.percent()


@contextmanager
def running_stack(bus: TestBus, stack: Sequence[tuple[str, Sequence[str]]],
                  timeout: float = 90.0) -> Iterator[list[ServiceProcess]]:
    """Start ``(service, args)`` processes on ``bus``, wait until each is alive, yield them, and
    always stop every one (benchmarks; tests use the ``start_service`` fixture)."""
    procs = [ServiceProcess(bus, name, extra) for name, extra in stack]
    try:
        for p in procs:
            p.wait_alive(timeout)
        yield procs
    finally:
        for p in procs:
            p.stop()

