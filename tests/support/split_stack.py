"""A Kagami stack spread over two hosts made of network namespaces (:mod:`support.netns`): a router
on host ``b``, services on either host joining it as clients, and the caller's own Zenoh session
(a :class:`support.harness.TestBus`) joining it over the unfaulted management link."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from .harness import ServiceProcess, TestBus
from .netns import TwoHosts, host_args
from .router import RouterProcess

ROUTER_PORT = 7447
REF_SOURCE = Path(__file__).resolve().parents[1] / "servo" / "ref_source.py"
"""The stand-in retarget process (200 Hz references) of the servo tests."""


class SplitStack:
    """Hosts ``a`` and ``b``, the router on ``b`` and the test's bus; every process started through
    :meth:`start` is stopped by :meth:`close` (a context manager)."""

    def __init__(self, robot: str = "talos") -> None:
        self.hosts = TwoHosts()
        self.robot = robot
        self.procs: list[ServiceProcess] = []
        self.others: list[subprocess.Popen] = []
        self.router: RouterProcess | None = None
        self.bus: TestBus | None = None
        try:
            self.router = RouterProcess("--listen", f"tcp/0.0.0.0:{ROUTER_PORT}", prefix=self.hosts.prefix("b"))
            self.router.wait_output("router listening on")
            self.bus = TestBus(robot, router=f"tcp/{self.hosts.b_from_here}:{ROUTER_PORT}")
        except Exception:
            self.close()
            raise

    def joins(self, host: str) -> Sequence[str]:
        """The flags that join a service on ``host`` to the router (loopback on ``b``, the link from ``a``)."""
        addr = "127.0.0.1" if host == "b" else self.hosts.b_from_a
        return host_args(f"tcp/{addr}:{ROUTER_PORT}", self.robot)

    def start(self, service: str, host: str, args: Sequence[str] = (), *, wait: float = 90.0) -> ServiceProcess:
        """``python -m kagami.<service> ARGS`` on ``host``, alive (its liveliness token seen)."""
        assert self.bus is not None
        p = ServiceProcess(self.bus, service, args, prefix=self.hosts.prefix(host), bus_args=self.joins(host))
        self.procs.append(p)
        return p.wait_alive(wait) if wait else p

    def ref_source(self, host: str) -> subprocess.Popen:
        """The stand-in retarget process on ``host`` (no model build: starts fast)."""
        p = subprocess.Popen([*self.hosts.prefix(host), sys.executable, str(REF_SOURCE), *self.joins(host)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        self.others.append(p)
        return p

    def close(self) -> None:
        for p in self.procs:
            p.stop()
        for o in self.others:
            if o.poll() is None:
                o.kill()
            o.wait(5)
        if self.bus is not None:
            self.bus.close()
        if self.router is not None:
            self.router.stop()
        self.hosts.close()

    def __enter__(self) -> SplitStack:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
