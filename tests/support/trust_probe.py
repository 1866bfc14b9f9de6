"""The unauthorized-publication probe of a secure router (``bench/trust.py``, ``bench/faults.py``).

Every principal of ``kagami.protocol.keys.PRINCIPALS`` logs in and puts on every key of the table
(its own and everyone else's health key, and a key of no one); clients with no credentials, a wrong
password and an unknown user try too. A subscriber that may read everything (``operator``) records
the (key, principal) pairs it receives, compared with what the key table allows.
"""

from __future__ import annotations

import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import zenoh

from kagami.protocol.keys import PRINCIPALS, TOPICS
from kagami.runtime.config import ZenohConfig
from kagami.runtime.session import open_session


@dataclass(frozen=True)
class ProbeResult:
    """``accepted``: (key, principal) pairs received that the table does not allow (target 0);
    ``blocked``: allowed pairs that never arrived (target 0); ``refused``: bad logins refused (of 3)."""

    accepted: int
    blocked: int
    refused: int


def client(endpoint: str, creds: str = "", user: str = "", **kw: str) -> ZenohConfig:
    """A client session's config for ``endpoint``, logged in as ``user`` from ``creds`` when given."""
    return ZenohConfig(mode="client", connect=(endpoint,), lease_ms=2000, credentials=creds, user=user, **kw)


def probe_unauthorized(endpoint: str, creds: Path) -> ProbeResult:
    """Try every key as every principal and without or with wrong credentials, through the secure
    router at ``endpoint`` (credentials directory ``creds`` from ``kagami certs``)."""
    robot = f"probe{uuid.uuid4().hex[:6]}"
    suffixes = [t.suffix if t.suffix != "health/*" else "health/servo" for t in TOPICS]
    suffixes += [f"health/{p.name}" for p in PRINCIPALS] + ["not/a/kagami/key"]
    allowed = {(t.suffix, p) for t in TOPICS for p in t.pub} | {(f"health/{p.name}", p.name) for p in PRINCIPALS}
    expected = {pair for pair in allowed if pair[0] in suffixes}
    got: set[tuple[str, str]] = set()
    lock = threading.Lock()
    prefix = f"kagami/{robot}/"

    def on_sample(s: zenoh.Sample) -> None:
        with lock:
            got.add((str(s.key_expr).removeprefix(prefix), s.payload.to_bytes().decode()))

    refused = 0
    bad = [client(endpoint), client(endpoint, str(creds), "servo", password="wrong-password"),
           client(endpoint, user="mallory", password=(creds / "servo" / "password").read_text().strip())]
    with open_session(client(endpoint, str(creds), "operator")) as watcher:
        sub = watcher.declare_subscriber(f"{prefix}**", on_sample)
        for c in bad:
            try:
                with open_session(c) as s:
                    for suffix in suffixes:
                        s.put(prefix + suffix, b"intruder")
            except RuntimeError:
                refused += 1
        sessions = [(p.name, open_session(client(endpoint, str(creds), p.name))) for p in PRINCIPALS]
        try:
            time.sleep(0.5)
            for _ in range(5):  # the first puts after a session opens may precede its routes
                for name, s in sessions:
                    for suffix in suffixes:
                        s.put(prefix + suffix, name.encode())
                time.sleep(0.1)
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                with lock:
                    if got >= expected:
                        break
                time.sleep(0.1)
            time.sleep(0.5)
        finally:
            for _, s in sessions:
                s.close()
        sub.undeclare()
    with lock:
        return ProbeResult(len(got - expected), len(expected - got), refused)
