"""A Zenoh router for deployments where services run as clients (docker-compose, several hosts).

The Zenoh library in router mode is the real Zenoh routing core (the same code as ``zenohd``,
without its REST/storage plugins). Services join it with ``--mode client --connect
tcp/HOST:7447`` (or ``KAGAMI_MODE=client KAGAMI_CONNECT=tcp/HOST:7447``)::

    python -m kagami.runtime.router --config deploy/zenoh-router.json5

With ``--credentials DIR`` (made by ``kagami certs DIR``) every client must log in with a user and
password from ``DIR/router/passwords`` and the router enforces the access control generated from
the key table (:mod:`kagami.runtime.access`; default deny; ``--access-control false`` turns only
that off); where every listen endpoint is ``tls/``, links are mutual TLS and a client's certificate
common name must match its user. Without credentials the router is open and says so at start.

Options (flag, env var ``KAGAMI_ROUTER_<OPTION>``): ``--config`` a Zenoh JSON5 config file,
``--listen`` endpoints that replace the file's (without a file: ``tcp/0.0.0.0:7447``, multicast
scouting off), ``--credentials``, ``--access-control``, ``--watch`` log services as their liveliness
tokens appear and vanish, ``--log-level``, ``--log-format``. Logs one line saying where it
listens; stops cleanly on SIGINT/SIGTERM (exit 0); exits 1 when it cannot listen.
"""

from __future__ import annotations

import json
import sys
import threading
from dataclasses import dataclass
from typing import Literal

import zenoh

from kagami.protocol.keys import ROOT

from . import config as cfgmod
from .access import access_control
from .config import opt
from .credentials import router_entries
from .log import setup_logging
from .shutdown import install_signal_handlers

DEFAULT_LISTEN = ("tcp/0.0.0.0:7447",)
"""Listen endpoints when neither the config file nor ``--listen`` names any."""

ALIVE_ALL = f"{ROOT}/*/@alive/*"
"""Liveliness tokens of every service of every robot namespace."""


@dataclass(frozen=True)
class RouterConfig:
    """Options of the Kagami Zenoh router."""

    config: str = opt("", "Zenoh JSON5 config file (mode must be router or absent)")
    listen: tuple[str, ...] = opt((), "endpoints to listen on, comma-separated (replace the file's; "
                                      f"default when neither names any: {DEFAULT_LISTEN[0]})")
    credentials: str = opt("", "credentials directory made by `kagami certs` (user dictionary, router certificate, "
                               "CA): clients must authenticate; empty: an open router")
    access_control: bool = opt(True, "with --credentials: enforce the access control generated from the key table")
    watch: bool = opt(True, "log each service whose liveliness token appears or vanishes")
    log_level: Literal["debug", "info", "warning", "error"] = opt("info", "log level")
    log_format: Literal["text", "json"] = opt("text", "log line format")


def router_config(cfg: RouterConfig) -> tuple[zenoh.Config, list[str]]:
    """The Zenoh config of the router and the endpoints it will listen on.

    Raises ValueError when the file asks for another mode (a router config must route).
    """
    zc = zenoh.Config.from_file(cfg.config) if cfg.config else zenoh.Config()
    mode = json.loads(zc.get_json("mode"))
    if mode not in (None, "router"):
        raise ValueError(f"{cfg.config}: mode is {mode!r}; the router needs mode \"router\" (or no mode)")
    zc.insert_json5("mode", '"router"')
    listen = list(cfg.listen)
    if not listen and cfg.config:
        listen = _router_endpoints(json.loads(zc.get_json("listen/endpoints")))
    if not listen:
        listen = list(DEFAULT_LISTEN)
    zc.insert_json5("listen/endpoints", json.dumps(listen))
    if not cfg.config:
        zc.insert_json5("scouting/multicast/enabled", "false")
    if any(e.startswith("tls/") for e in listen) and not cfg.credentials:
        raise ValueError(f"tls/ endpoints ({', '.join(listen)}) need --credentials (a certificate; `kagami certs DIR`)")
    if cfg.credentials:
        for path, value in router_entries(cfg.credentials).items():
            zc.insert_json5(path, json.dumps(value))
        if cfg.access_control:
            tls = all(e.startswith("tls/") for e in listen)
            zc.insert_json5("access_control", json.dumps(access_control(tls=tls)))
    return zc, listen


def security_summary(cfg: RouterConfig, listen: list[str]) -> str:
    """One line saying how protected the router is (logged at start)."""
    if not cfg.credentials:
        return "OPEN: no authentication, no access control (any client may publish any key; see `kagami certs`)"
    tls = "mutual TLS" if all(e.startswith("tls/") for e in listen) else "no TLS (tcp)"
    acl = "access control from the key table (default deny)" if cfg.access_control else "NO access control"
    return f"user/password authentication, {acl}, {tls}"


def _router_endpoints(value: object) -> list[str]:
    """``listen/endpoints`` is either a list or a per-mode map ({router: [...], peer: [...]})."""
    if isinstance(value, dict):
        value = value.get("router", [])
    return [str(v) for v in value] if isinstance(value, list) else []


def run(cfg: RouterConfig) -> int:
    """Run the router until SIGINT/SIGTERM; returns the exit code."""
    log = setup_logging("router", cfg.log_level, cfg.log_format)
    stop = threading.Event()
    install_signal_handlers(stop)
    try:
        zc, listen = router_config(cfg)
        session = zenoh.open(zc)
    except (ValueError, zenoh.ZError) as exc:
        log.error(f"cannot start the router: {exc}", extra={"config": cfg.config or "(built-in)"})
        return 1
    watcher = None
    try:
        if cfg.watch:
            def on_token(sample: zenoh.Sample) -> None:
                _, robot, _, service = str(sample.key_expr).split("/", 3)
                up = sample.kind == zenoh.SampleKind.PUT
                log.info("service up" if up else "service down", extra={"robot": robot, "service_id": service})

            watcher = session.liveliness().declare_subscriber(ALIVE_ALL, on_token, history=True)
        summary = security_summary(cfg, listen)
        (log.warning if summary.startswith("OPEN") else log.info)(f"router security: {summary}")
        log.info(f"router listening on {', '.join(listen)}",
                 extra={"listen": ",".join(listen), "zid": str(session.info.zid()), "config": cfg.config or "(built-in)"})
        while not stop.wait(0.25):  # a timed wait: a signal taken by one of Zenoh's threads wakes no
            pass                    # untimed wait, and Python runs its handler only on the main thread
        log.info("stopping")
    finally:
        if watcher is not None:
            watcher.undeclare()
        session.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    cfg = cfgmod.parse(RouterConfig, argv, prog="kagami-router", description=__doc__.split("\n\n")[0] + " Every option can also be set by environment variable "
                       "KAGAMI_ROUTER_<OPTION> (upper case, '-' as '_').",
                       env_prefix="KAGAMI_ROUTER")
    return run(cfg)


if __name__ == "__main__":
    sys.exit(main())
