"""Command-line tools that join the network (``kagami echo``, ``record``, ``sim push`` …): one
argument parser with the connection options of every Kagami process, and one node factory."""

from __future__ import annotations

import argparse
import dataclasses
import os

from . import config as cfgmod
from .node import Node


def tool_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """``kagami <prog>`` parser carrying the common connection options (``--robot``, ``--connect`` …)."""
    parser = argparse.ArgumentParser(prog=f"kagami {prog}", description=description)
    cfgmod.add_arguments(parser, cfgmod.CommonConfig, group="connection options")
    return parser


def tool_node(args: argparse.Namespace, name: str, *, announce: bool = False, principal: str = "operator") -> Node:
    """A node for a tool: options from ``args`` and ``KAGAMI_*``; a unique id unless one is given.

    ``announce=False``: no liveliness token and no health (the tool is not a service).
    ``principal``: whose credentials it uses (``kagami.protocol.keys.PRINCIPALS``; ``--user`` wins).
    """
    common = cfgmod.build(cfgmod.CommonConfig, args, os.environ, "KAGAMI")
    if not common.service_id:
        sid = name if announce else f"cli-{name}-{os.getpid()}"
        common = dataclasses.replace(common, service_id=sid)
    return Node(name if announce else f"cli-{name}", common, announce=announce, principal=principal)
