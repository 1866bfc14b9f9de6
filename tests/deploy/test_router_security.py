"""The router with credentials (``--credentials DIR`` from ``kagami certs``) as a real process on
loopback, mutual TLS: clients without or with wrong credentials are refused, every principal may
publish exactly the keys the key table gives it (its own health key and liveliness token included),
may subscribe only to what it reads, and the owners still get through."""

from __future__ import annotations

import json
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
from kagami.protocol.keys import PRINCIPALS, TOPICS
from kagami.runtime.certs import make_credentials
from kagami.runtime.config import ZenohConfig
from kagami.runtime.session import open_session, zenoh_config
from support.harness import free_port
from support.router import RouterProcess

ROUNDS = 6
"""Each put is repeated: the first ones after a session opens may precede its routes (platform fact)."""


@pytest.fixture(scope="module")
def credentials(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("credentials")
    make_credentials(directory)
    return directory


@pytest.fixture(scope="module")
def secure_router(credentials: Path) -> Iterator[str]:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    proc = RouterProcess("--credentials", str(credentials), "--listen", endpoint)
    try:
        out = proc.wait_output(f"router listening on {endpoint}")
        assert "access control from the key table (default deny), mutual TLS" in out, out
        yield endpoint
    finally:
        proc.stop()


def login(endpoint: str, credentials: Path, user: str, **kw: str) -> zenoh.Session:
    return open_session(ZenohConfig(mode="client", connect=(endpoint,), lease_ms=2000, credentials=str(credentials),
                                    user=user, **kw))


class Inbox:
    """Every sample on ``kagami/<robot>/**`` as (suffix, payload)."""

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        self.got: set[tuple[str, str]] = set()
        self.lock = threading.Lock()
        prefix = f"kagami/{robot}/"

        def on_sample(sample: zenoh.Sample) -> None:
            with self.lock:
                self.got.add((str(sample.key_expr).removeprefix(prefix), sample.payload.to_bytes().decode()))

        self.sub = session.declare_subscriber(f"{prefix}**", on_sample)

    def snapshot(self) -> set[tuple[str, str]]:
        with self.lock:
            return set(self.got)


def _suffixes() -> list[str]:
    return [t.suffix if t.suffix != "health/*" else "health/servo" for t in TOPICS]


def _put_everything(session: zenoh.Session, robot: str, tag: str, suffixes: list[str]) -> None:
    for _ in range(ROUNDS):
        for suffix in suffixes:
            session.put(f"kagami/{robot}/{suffix}", tag.encode())
        time.sleep(0.1)


def test_no_or_wrong_credentials_cannot_even_connect(secure_router: str, credentials: Path, tmp_path: Path) -> None:
    robot = f"sec{uuid.uuid4().hex[:6]}"
    with login(secure_router, credentials, "operator") as watcher:
        inbox = Inbox(watcher, robot)
        attempts = {
            "no credentials": ZenohConfig(mode="client", connect=(secure_router,)),
            "wrong password": ZenohConfig(mode="client", connect=(secure_router,), credentials=str(credentials),
                                          user="servo", password="not-the-password"),
            # a real password under a name the dictionary does not hold
            "unknown user": ZenohConfig(mode="client", connect=(secure_router,), user="mallory",
                                        password=(credentials / "servo" / "password").read_text().strip()),
        }
        for what, cfg in attempts.items():
            with pytest.raises(RuntimeError, match="cannot open Zenoh session"):
                session = open_session(cfg)
                _put_everything(session, robot, what, _suffixes())  # only reached if the router let it in
                session.close()
        time.sleep(0.5)
        assert inbox.snapshot() == set(), "an unauthenticated client reached a subscriber"
        inbox.sub.undeclare()


def test_each_principal_publishes_exactly_its_own_keys(secure_router: str, credentials: Path) -> None:
    """Every principal puts on every key of the table (and on servo's health key); the operator (who
    reads everything) receives exactly the (key, principal) pairs the table allows."""
    robot = f"sec{uuid.uuid4().hex[:6]}"
    suffixes = _suffixes() + [f"health/{p.name}" for p in PRINCIPALS] + ["not/a/kagami/key"]
    allowed = {(t.suffix, p) for t in TOPICS for p in t.pub}
    allowed |= {(f"health/{p.name}", p.name) for p in PRINCIPALS}
    with login(secure_router, credentials, "operator") as watcher:
        inbox = Inbox(watcher, robot)
        sessions = [login(secure_router, credentials, p.name) for p in PRINCIPALS]
        try:
            time.sleep(0.5)
            for p, s in zip(PRINCIPALS, sessions):
                _put_everything(s, robot, p.name, suffixes)
            expected = {(suffix, who) for suffix, who in allowed if suffix in suffixes}
            deadline = time.monotonic() + 10
            while inbox.snapshot() != expected and time.monotonic() < deadline:
                time.sleep(0.1)
            got = inbox.snapshot()
        finally:
            for s in sessions:
                s.close()
        inbox.sub.undeclare()
    assert not (got - expected), f"publications the key table does not allow reached a subscriber: {sorted(got - expected)}"
    assert not (expected - got), f"owners blocked: {sorted(expected - got)}"
    assert ("robot/command", "servo") in got and ("servo/command", "console") in got
    assert not any(k == "servo/command" and who not in ("speech", "console", "operator") for k, who in got)


def test_only_readers_may_subscribe(secure_router: str, credentials: Path) -> None:
    robot = f"sec{uuid.uuid4().hex[:6]}"
    key = f"kagami/{robot}/robot/command"
    got: dict[str, int] = {"sim": 0, "console": 0}
    with login(secure_router, credentials, "sim") as sim, login(secure_router, credentials, "console") as console, \
            login(secure_router, credentials, "servo") as servo:
        subs = [s.declare_subscriber(key, lambda _, n=name: got.__setitem__(n, got[n] + 1))
                for name, s in (("sim", sim), ("console", console))]
        time.sleep(0.5)
        _put_everything(servo, robot, "servo", ["robot/command"])
        deadline = time.monotonic() + 10
        while got["sim"] == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.3)
        for sub in subs:
            sub.undeclare()
    assert got["sim"] > 0, "the simulator (a reader of robot/command) got nothing"
    assert got["console"] == 0, "the console subscribed to robot/command, which it does not read"


def test_liveliness_tokens_only_under_own_ids(secure_router: str, credentials: Path) -> None:
    robot = f"sec{uuid.uuid4().hex[:6]}"
    with login(secure_router, credentials, "operator") as watcher:
        sessions = {p.name: login(secure_router, credentials, p.name) for p in PRINCIPALS if p.name in ("sim", "console")}
        try:
            tokens = [sessions["sim"].liveliness().declare_token(alive_key(robot, "sim")),
                      sessions["console"].liveliness().declare_token(alive_key(robot, "servo"))]  # a forged servo
            deadline = time.monotonic() + 10
            seen: set[str] = set()
            while "sim" not in seen and time.monotonic() < deadline:
                seen = {str(r.ok.key_expr).rsplit("/", 1)[-1]
                        for r in watcher.liveliness().get(alive_prefix(robot), timeout=1) if r.ok is not None}
            time.sleep(0.3)
            seen |= {str(r.ok.key_expr).rsplit("/", 1)[-1]
                     for r in watcher.liveliness().get(alive_prefix(robot), timeout=1) if r.ok is not None}
            for t in tokens:
                t.undeclare()
        finally:
            for s in sessions.values():
                s.close()
    assert seen == {"sim"}, f"liveliness tokens through the router: {seen} (the console must not pass for the servo)"


def test_a_real_service_logs_in_and_its_health_comes_through(secure_router: str, credentials: Path) -> None:
    """``python -m kagami.sync --credentials DIR`` over mutual TLS: token and ServiceHealth arrive, to a
    wildcard subscriber too (``health/*``, as the console and `kagami status` subscribe: the service's
    declared publishers send only where the router tells them of a matching subscriber)."""
    robot = f"sec{uuid.uuid4().hex[:6]}"
    seen = threading.Event()
    health = threading.Event()
    with login(secure_router, credentials, "operator") as watcher:
        sub = watcher.liveliness().declare_subscriber(
            alive_key(robot, "sync"), lambda s: seen.set() if s.kind == zenoh.SampleKind.PUT else None, history=True)
        hsub = watcher.declare_subscriber(f"kagami/{robot}/health/*", lambda _: health.set())
        log = tempfile.TemporaryFile(mode="w+")
        svc = subprocess.Popen([sys.executable, "-m", "kagami.sync", "--robot", robot, "--mode", "client",
                                "--connect", secure_router, "--lease-ms", "2000"], stdout=log, stderr=subprocess.STDOUT,
                               env={**os.environ, "KAGAMI_CREDENTIALS": str(credentials)}, start_new_session=True)
        try:
            deadline = time.monotonic() + 60
            while not (seen.is_set() and health.is_set()) and svc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.1)
            log.seek(0)
            assert seen.is_set() and health.is_set(), f"sync never came through (token {seen.is_set()}, health " \
                                                      f"{health.is_set()}); output:\n{log.read()}"
            # `kagami status` takes the credentials (it logs in as `operator`) and sees sync
            out = subprocess.run([sys.executable, "-m", "kagami.cli", "status", "--json", "--wait", "2", "--robot",
                                  robot, "--mode", "client", "--connect", secure_router, "--credentials",
                                  str(credentials)], capture_output=True, text=True, timeout=120)
            assert out.returncode == 0, out.stderr
            assert json.loads(out.stdout)["sync"]["alive"] is True, out.stdout
            assert json.loads(out.stdout)["sync"]["state"] != "unknown", f"no ServiceHealth in kagami status: {out.stdout}"
        finally:
            if svc.poll() is None:
                os.killpg(svc.pid, signal.SIGTERM)
                try:
                    svc.wait(15)
                except subprocess.TimeoutExpired:
                    os.killpg(svc.pid, signal.SIGKILL)
                    svc.wait(5)
        sub.undeclare()
        hsub.undeclare()


def test_router_without_credentials_says_it_is_open() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = RouterProcess("--listen", endpoint)
    try:
        out = proc.wait_output(f"router listening on {endpoint}")
        assert "OPEN: no authentication, no access control" in out, out
    finally:
        proc.stop()


def test_router_refuses_tls_without_credentials() -> None:
    proc = RouterProcess("--listen", f"tls/127.0.0.1:{free_port()}")
    try:
        assert proc.proc.wait(30) == 1
        assert "need --credentials" in proc.output(), proc.output()
    finally:
        proc.stop()


def test_a_password_without_its_certificate_publishes_nothing(secure_router: str, credentials: Path) -> None:
    """The servo's password presented with the console's certificate: the link opens (both are
    valid) but the subject needs user and certificate common name to agree, so nothing is allowed."""
    robot = f"sec{uuid.uuid4().hex[:6]}"
    zc = zenoh_config(ZenohConfig(mode="client", connect=(secure_router,), lease_ms=2000,
                                  credentials=str(credentials), user="servo"))
    zc.insert_json5("transport/link/tls/connect_certificate", json.dumps(str(credentials / "console" / "cert.pem")))
    zc.insert_json5("transport/link/tls/connect_private_key", json.dumps(str(credentials / "console" / "key.pem")))
    with login(secure_router, credentials, "operator") as watcher:
        inbox = Inbox(watcher, robot)
        try:
            mixed = zenoh.open(zc)
        except zenoh.ZError:
            mixed = None  # refused outright: as good
        if mixed is not None:
            with mixed:
                time.sleep(0.3)
                _put_everything(mixed, robot, "mixed", _suffixes())
        time.sleep(1.0)
        assert inbox.snapshot() == set(), f"a mismatched user/certificate published: {inbox.snapshot()}"
        inbox.sub.undeclare()


def test_user_password_over_tcp_authenticates_and_the_acl_still_applies(credentials: Path) -> None:
    """A router with credentials on a tcp/ endpoint (no TLS): user/password and the ACL, subjects by
    user name only."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = RouterProcess("--credentials", str(credentials), "--listen", endpoint)
    robot = f"sec{uuid.uuid4().hex[:6]}"
    try:
        out = proc.wait_output(f"router listening on {endpoint}")
        assert "access control from the key table (default deny), no TLS (tcp)" in out, out
        with pytest.raises(RuntimeError, match="cannot open Zenoh session"):
            open_session(ZenohConfig(mode="client", connect=(endpoint,))).close()
        pw = {name: (credentials / name / "password").read_text().strip() for name in ("operator", "servo", "sim")}
        cfg = {name: ZenohConfig(mode="client", connect=(endpoint,), lease_ms=2000, user=name, password=pw[name])
               for name in pw}
        with open_session(cfg["operator"]) as watcher:
            inbox = Inbox(watcher, robot)
            with open_session(cfg["servo"]) as servo, open_session(cfg["sim"]) as sim:
                time.sleep(0.3)
                _put_everything(servo, robot, "servo", ["robot/command"])
                _put_everything(sim, robot, "sim", ["robot/command", "servo/command"])
                deadline = time.monotonic() + 10
                while not inbox.snapshot() and time.monotonic() < deadline:
                    time.sleep(0.05)
                time.sleep(0.3)
            assert inbox.snapshot() == {("robot/command", "servo")}, inbox.snapshot()
            inbox.sub.undeclare()
    finally:
        proc.stop()
