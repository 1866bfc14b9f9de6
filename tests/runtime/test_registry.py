"""The service registry: one port per service, one name per command, every target importable."""

from __future__ import annotations

import importlib.util

from kagami.cli.main import BUILTINS
from kagami.runtime.registry import (LOCAL_BASE_PORT, SERVICES, TOOL_PACKAGES, local_endpoint, local_mesh,
                                     package_commands)


def test_port_indices_are_the_start_order() -> None:
    assert [s.port_index for s in SERVICES] == list(range(len(SERVICES)))
    assert local_endpoint(SERVICES[0].name) == f"tcp/127.0.0.1:{LOCAL_BASE_PORT}"
    assert len(set(local_mesh())) == len(SERVICES) and local_endpoint("sync") not in local_mesh("sync")


def test_command_names_are_unique_and_every_target_exists() -> None:
    provided = [c.name for p in (*SERVICES, *TOOL_PACKAGES) for c in p.commands]
    assert len(set(provided)) == len(provided), f"a command is provided twice: {provided}"
    assert not set(package_commands()) & {c.name for c in BUILTINS}
    for command in (*BUILTINS, *package_commands().values()):
        module, _, func = command.target.partition(":")
        assert func and importlib.util.find_spec(module) is not None, f"{command.name}: {command.target}"
    for s in SERVICES:
        assert importlib.util.find_spec(s.module) is not None, f"{s.name}: {s.module}"
