"""The Kagami router (python -m kagami.runtime.router) as a real process: it routes data and
liveliness between client sessions, says where it listens, stops cleanly, refuses bad configs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from kagami.protocol import alive_key, alive_prefix
from kagami.runtime.config import ZenohConfig
from kagami.runtime.session import open_session
from support.harness import free_port
from support.router import RouterProcess

ROUTER_CONFIG = Path(__file__).resolve().parents[2] / "deploy" / "zenoh-router.json5"


@pytest.fixture
def router() -> Iterator[tuple[RouterProcess, str]]:
    """The router on the shipped config, listening on a free loopback port."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = RouterProcess("--config", str(ROUTER_CONFIG), "--listen", endpoint)
    try:
        proc.wait_output(f"router listening on {endpoint}")
        yield proc, endpoint
    finally:
        proc.stop()


def client(endpoint: str) -> zenoh.Session:
    return open_session(ZenohConfig(mode="client", connect=(endpoint,), lease_ms=2000))


def test_router_routes_data_between_two_clients(router) -> None:
    _, endpoint = router
    got: list[bytes] = []
    arrived = threading.Event()
    key = f"kagami/routertest-{uuid.uuid4().hex[:6]}/probe"
    with client(endpoint) as a, client(endpoint) as b:
        def on_sample(sample: zenoh.Sample) -> None:
            got.append(sample.payload.to_bytes())
            arrived.set()

        sub = a.declare_subscriber(key, on_sample)
        pub = b.declare_publisher(key)
        deadline = time.monotonic() + 15
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        assert pub.matching_status.matching, "the subscriber never matched through the router"
        for i in range(20):  # the first put after matching may still be lost (platform fact)
            pub.put(f"hello {i}".encode())
            if arrived.wait(0.2):
                break
        assert arrived.wait(5), "no sample came through the router"
        assert got[0].startswith(b"hello ")
        pub.undeclare()
        sub.undeclare()


def test_router_carries_liveliness_and_logs_services(router) -> None:
    proc, endpoint = router
    robot = f"rt{uuid.uuid4().hex[:6]}"
    events: list[tuple[str, bool]] = []
    changed = threading.Condition()
    with client(endpoint) as watcher:
        def on_token(sample: zenoh.Sample) -> None:
            with changed:
                events.append((str(sample.key_expr).rsplit("/", 1)[-1], sample.kind == zenoh.SampleKind.PUT))
                changed.notify_all()

        sub = watcher.liveliness().declare_subscriber(alive_prefix(robot), on_token, history=True)
        with client(endpoint) as svc:
            token = svc.liveliness().declare_token(alive_key(robot, "fakeless"))
            with changed:
                assert changed.wait_for(lambda: ("fakeless", True) in events, 15), events
            found = False
            deadline = time.monotonic() + 10
            while not found and time.monotonic() < deadline:  # a query right after the token can miss it
                found = any(r.ok is not None for r in watcher.liveliness().get(alive_key(robot, "fakeless"), timeout=1))
            assert found, "liveliness query through the router found no token"
            proc.wait_output(f"service up\" robot={robot} service_id=fakeless", 15)
            token.undeclare()
            with changed:
                assert changed.wait_for(lambda: ("fakeless", False) in events, 15), events
        proc.wait_output(f"service down\" robot={robot} service_id=fakeless", 15)
        sub.undeclare()


def test_a_real_service_joins_through_the_router_as_a_client(router) -> None:
    """``python -m kagami.sync --mode client --connect <router>``: its token is seen via the router."""
    _, endpoint = router
    robot = f"rt{uuid.uuid4().hex[:6]}"
    seen = threading.Event()
    with client(endpoint) as watcher:
        sub = watcher.liveliness().declare_subscriber(
            alive_key(robot, "sync"), lambda s: seen.set() if s.kind == zenoh.SampleKind.PUT else None, history=True)
        log = tempfile.TemporaryFile(mode="w+")
        svc = subprocess.Popen([sys.executable, "-m", "kagami.sync", "--robot", robot, "--mode", "client",
                                "--connect", endpoint, "--lease-ms", "2000"], stdout=log, stderr=subprocess.STDOUT,
                               start_new_session=True)
        try:
            deadline = time.monotonic() + 60
            while not seen.is_set() and svc.poll() is None and time.monotonic() < deadline:
                seen.wait(0.1)
            log.seek(0)
            assert seen.is_set(), f"sync's token never came through the router; output:\n{log.read()}"
        finally:
            if svc.poll() is None:
                os.killpg(svc.pid, signal.SIGTERM)
                try:
                    svc.wait(15)
                except subprocess.TimeoutExpired:
                    os.killpg(svc.pid, signal.SIGKILL)
                    svc.wait(5)
        assert svc.returncode == 0, "sync did not stop cleanly on SIGTERM"
        sub.undeclare()


def test_router_stops_cleanly_on_sigterm_and_sigint() -> None:
    for sig in (signal.SIGTERM, signal.SIGINT):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        proc = RouterProcess("--listen", endpoint, "--log-format", "json")
        try:
            out = proc.wait_output(f'"router listening on {endpoint}"')
            assert '"listen": "' + endpoint in out
            with client(endpoint):
                pass  # a client was connected before the signal
            os.killpg(proc.proc.pid, sig)
            assert proc.proc.wait(15) == 0, proc.output()
            assert '"msg": "stopping"' in proc.output()
        finally:
            proc.stop()


def test_router_refuses_a_config_in_another_mode(tmp_path) -> None:
    cfg = tmp_path / "peer.json5"
    cfg.write_text('{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:0"] } }')
    proc = RouterProcess("--config", str(cfg))
    try:
        assert proc.proc.wait(30) == 1
        assert "needs mode \\\"router\\\"" in proc.output() or 'needs mode "router"' in proc.output(), proc.output()
    finally:
        proc.stop()


def test_router_exits_with_an_error_when_its_port_is_taken(router) -> None:
    _, endpoint = router
    proc = RouterProcess("--listen", endpoint)
    try:
        assert proc.proc.wait(30) == 1
        assert "cannot start the router" in proc.output(), proc.output()
    finally:
        proc.stop()


def _healthcheck(endpoint: str, *args: str, robot: str = "talos") -> subprocess.CompletedProcess[str]:
    """deploy/healthcheck.py as the containers run it: configured by KAGAMI_* environment only."""
    env = {**os.environ, "KAGAMI_MODE": "client", "KAGAMI_CONNECT": endpoint, "KAGAMI_ROBOT": robot}
    return subprocess.run([sys.executable, str(ROUTER_CONFIG.parent / "healthcheck.py"), *args], env=env,
                          capture_output=True, text=True, timeout=60)


def test_healthcheck_sees_a_token_through_the_router_and_fails_without_one(router) -> None:
    _, endpoint = router
    robot = f"hc{uuid.uuid4().hex[:6]}"
    assert _healthcheck(endpoint, "--router").returncode == 0
    missing = _healthcheck(endpoint, "sync", robot=robot)
    assert missing.returncode == 1 and f"kagami/{robot}/@alive/sync" in missing.stderr, missing.stderr
    with client(endpoint) as svc:
        token = svc.liveliness().declare_token(alive_key(robot, "sync"))
        present = _healthcheck(endpoint, "sync", robot=robot)
        assert present.returncode == 0, present.stderr
        token.undeclare()


def test_healthcheck_fails_when_no_router_answers() -> None:
    dead = f"tcp/127.0.0.1:{free_port()}"
    for args in (("--router",), ("sync",)):
        out = _healthcheck(dead, *args)
        assert out.returncode == 1 and "cannot open Zenoh session" in out.stderr, out.stderr
