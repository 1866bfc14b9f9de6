"""Open a Zenoh session from a typed :class:`ZenohConfig` (no other module builds Zenoh configs)."""

from __future__ import annotations

import json

import zenoh

from .config import ZenohConfig
from .credentials import client_entries, resolve
from .registry import local_endpoint, local_mesh, service_names


CLIENT_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
"""Reconnection of a client to its router (Zenoh's default backs off to 4 s: a router restarted
after a crash was rejoined 2.2 s after it was back, measured by ``tests/faults/test_router_restart.py``)."""


def principal_of(cfg: ZenohConfig, service: str | None, principal: str | None = None) -> str:
    """The Zenoh username of a process: ``--user``, else the tool's principal, else the service name."""
    return cfg.user or principal or service or "operator"


def zenoh_config(cfg: ZenohConfig, service: str | None = None, principal: str | None = None) -> zenoh.Config:
    """The Zenoh config for one process.

    Peer mode with no explicit endpoints joins the embedded local stack: it listens on its
    service's loopback port (when it is a stack service) and connects to every other one.
    With credentials (``--credentials``, ``--password-file`` or ``KAGAMI_PASSWORD``) it authenticates
    as its principal (user/password; mutual TLS where the credentials have a CA).
    Raises ValueError when a credentials file is missing.
    """
    zc = zenoh.Config.from_file(cfg.zenoh_config) if cfg.zenoh_config else zenoh.Config()
    zc.insert_json5("mode", json.dumps(cfg.mode))
    connect = cfg.connect
    listen = cfg.listen
    if cfg.mode == "peer" and not connect and not listen:
        connect = local_mesh(exclude=service)
        listen = (local_endpoint(service),) if service in service_names() else ()
    if cfg.mode == "client" and not connect:
        raise ValueError("client mode needs --connect tcp/HOST:PORT (the router's endpoint)")
    zc.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if cfg.mode == "peer":
        zc.insert_json5("listen/endpoints", json.dumps(list(listen)))
    else:  # a client that lost its router (restarted, link partitioned) tries again every second at most
        zc.insert_json5("connect/retry", json.dumps(CLIENT_RETRY))
    zc.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast))
    zc.insert_json5("transport/link/tx/lease", json.dumps(cfg.lease_ms))
    creds = resolve(principal_of(cfg, service, principal), password=cfg.password, password_file=cfg.password_file,
                    directory=cfg.credentials)
    if creds is not None:
        for path, value in client_entries(creds).items():
            zc.insert_json5(path, json.dumps(value))
    return zc


def open_session(cfg: ZenohConfig, service: str | None = None, principal: str | None = None) -> zenoh.Session:
    """Open a session; raises RuntimeError with the endpoint in the message when it cannot (wrong
    credentials included: the router refuses the link) and ValueError for missing credential files."""
    zc = zenoh_config(cfg, service, principal)
    try:
        return zenoh.open(zc)
    except zenoh.ZError as exc:
        raise RuntimeError(f"cannot open Zenoh session (mode={cfg.mode}, connect={list(cfg.connect)}, "
                           f"listen={list(cfg.listen)}, user={principal_of(cfg, service, principal)}): {exc}") from exc
