"""Runtime shared by every Kagami service: config, Zenoh session, node, rate loop, health, shutdown.

The public face, what services and tools import: ``from kagami.runtime import Node, opt, run_service``.
Each name is imported on first use, so the ``kagami`` command, which reads only the service
registry (:mod:`kagami.runtime.registry`), starts without loading Zenoh and numpy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_PUBLIC: dict[str, str] = {
    "CommonConfig": "config", "ZenohConfig": "config", "nest": "config", "opt": "config",
    "profile_opt": "config",
    "Node": "node", "Publisher": "node",
    "EXIT_ERROR": "service", "EXIT_OK": "service", "EXIT_USAGE": "service", "run_service": "service",
    "install_signal_handlers": "shutdown",
    "tool_node": "tool", "tool_parser": "tool",
}
"""Public name -> the module of this package that defines it."""

__all__ = list(_PUBLIC)


def __getattr__(name: str) -> Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_PUBLIC[name]}", __name__), name)


if TYPE_CHECKING:
    from .config import CommonConfig, ZenohConfig, nest, opt, profile_opt
    from .node import Node, Publisher
    from .service import EXIT_ERROR, EXIT_OK, EXIT_USAGE, run_service
    from .shutdown import install_signal_handlers
    from .tool import tool_node, tool_parser
