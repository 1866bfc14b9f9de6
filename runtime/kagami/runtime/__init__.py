"""Runtime shared by every Kagami service: config, Zenoh session, node, rate loop, health, shutdown.

The public face, what services and tools import: ``from kagami.runtime import Node, opt, run_service``.
The service registry is :mod:`kagami.runtime.registry`.
"""

from .config import CommonConfig, ZenohConfig, opt
from .node import Node, Publisher
from .service import EXIT_ERROR, EXIT_OK, EXIT_USAGE, run_service
from .shutdown import install_signal_handlers
from .tool import tool_node, tool_parser

__all__ = ["CommonConfig", "ZenohConfig", "opt", "Node", "Publisher", "EXIT_ERROR", "EXIT_OK", "EXIT_USAGE",
           "run_service", "install_signal_handlers", "tool_node", "tool_parser"]
