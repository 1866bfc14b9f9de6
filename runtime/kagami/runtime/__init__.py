"""Runtime shared by every Kagami service: config, Zenoh session, node, rate loop, health, shutdown."""

from .config import CommonConfig, ZenohConfig, opt
from .loop import LoopTimer, RateLoop, sleep_until
from .node import Node, Publisher, new_header
from .service import EXIT_NOT_IMPLEMENTED, not_implemented, run_service

__all__ = ["CommonConfig", "ZenohConfig", "opt", "LoopTimer", "RateLoop", "sleep_until", "Node", "Publisher",
           "new_header", "EXIT_NOT_IMPLEMENTED", "not_implemented", "run_service"]
