"""Entry point shared by every service: config, logging, node, signals, clean exit.

A service module provides a config dataclass and a ``setup(node, config)`` function that
declares its subscribers, publishers and loops; :func:`run_service` does everything else::

    def main(argv=None) -> int:
        return run_service("sync", SyncConfig, setup, argv, description=__doc__)
"""

from __future__ import annotations

import argparse
import faulthandler
import logging
import os
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from . import config as cfgmod
from .log import setup_logging
from .node import Node
from .shutdown import install_signal_handlers

C = TypeVar("C")

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2
"""Exit code of a configuration error (``kagami up`` does not restart the service)."""

SHUTDOWN_GRACE_S = 8.0
"""Clean-up longer than this after a stop request is a stall: the thread stacks are dumped to
stderr (for diagnosis) and the process exits anyway, so a stop request always stops it."""


def _shutdown_watchdog(log: logging.Logger) -> threading.Timer:
    def stalled() -> None:
        log.error(f"shutdown stalled for {SHUTDOWN_GRACE_S:.0f} s; thread stacks follow; exiting anyway")
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stderr.flush()
        os._exit(EXIT_OK)

    timer = threading.Timer(SHUTDOWN_GRACE_S, stalled)
    timer.daemon = True
    return timer


def parse_service_args(name: str, config_cls: type[C] | None, argv: Sequence[str] | None,
                       description: str = "") -> tuple[cfgmod.CommonConfig, C | None]:
    """Parse common and service options. Env: KAGAMI_<OPTION> and KAGAMI_<SERVICE>_<OPTION>."""
    env_prefix = f"KAGAMI_{name.upper()}"
    epilog = "Every option can also be set by environment variable: KAGAMI_<OPTION> for common options"
    if config_cls is not None:
        epilog += f", {env_prefix}_<OPTION> for {name} options"
    parser = argparse.ArgumentParser(prog=f"kagami-{name}", description=description.strip() or None,
                                     epilog=epilog + " (upper case, '-' as '_').",
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    cfgmod.add_arguments(parser, cfgmod.CommonConfig, group="common options")
    if config_cls is not None:
        cfgmod.add_arguments(parser, config_cls, group=f"{name} options")
    args = parser.parse_args(list(argv) if argv is not None else None)
    common = cfgmod.build(cfgmod.CommonConfig, args, os.environ, "KAGAMI")
    service = (cfgmod.resolve_defaults(cfgmod.build(config_cls, args, os.environ, env_prefix), common)
               if config_cls is not None else None)
    return common, service


def run_service(name: str, config_cls: type[C], setup: Callable[[Node, C], Any],
                argv: Sequence[str] | None = None, *, description: str = "") -> int:
    """Run one service until SIGINT/SIGTERM; returns the process exit code.

    ``setup`` may return an object with a ``close()`` method, called on shutdown before the node
    closes (to stop the service's own threads or devices).
    """
    try:
        common, service_cfg = parse_service_args(name, config_cls, argv, description)
    except ValueError as exc:  # a nested config (a core's settings) refused its values
        print(f"kagami-{name}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    log = setup_logging(common.service_id or name, common.log_level, common.log_format)
    try:
        node = Node(name, common, log=log)
    except (RuntimeError, ValueError) as exc:
        log.error(str(exc))
        return EXIT_ERROR
    install_signal_handlers(node.stop)
    resource = None
    try:
        try:
            resource = setup(node, service_cfg)  # type: ignore[arg-type]
        except (OSError, ValueError, KeyError) as exc:
            log.error(f"cannot start: {exc}")
            return EXIT_USAGE
        node.run()
        log.info("stopping")
        return EXIT_OK
    finally:
        node.stop.set()
        watchdog = _shutdown_watchdog(log)
        watchdog.start()
        if resource is not None and hasattr(resource, "close"):
            resource.close()
        node.close()
        watchdog.cancel()

