"""The one registry of Kagami's services and of the ``kagami`` sub-commands their packages provide.

``kagami up`` starts :data:`SERVICES`, a Zenoh session of the embedded (router-less) stack listens
on its service's port (``LOCAL_BASE_PORT + port_index``), the CLI finds package commands here, and
the tests check ``docker-compose.yml`` against it (one container per service, plus the router).
Modules and command targets are strings: the registry imports no service.
"""

from __future__ import annotations

from dataclasses import dataclass

LOCAL_BASE_PORT = 7447
"""The embedded (router-less) stack: a service listens on tcp/127.0.0.1:(base + its port index)."""


@dataclass(frozen=True)
class Command:
    """A ``kagami <name>`` sub-command: ``target`` is ``"module:function"`` (``function(argv) -> int``)."""

    name: str
    target: str
    help: str


@dataclass(frozen=True)
class Service:
    """A stack service: ``python -m <module>``, its port index, the sub-commands its package provides."""

    name: str
    module: str
    port_index: int
    commands: tuple[Command, ...] = ()


@dataclass(frozen=True)
class ToolPackage:
    """A package that runs no service but provides sub-commands."""

    name: str
    commands: tuple[Command, ...]


SERVICES: tuple[Service, ...] = (
    Service("perception", "kagami.perception", 0, (
        Command("headpose", "kagami.perception.cli:headpose_main", "offline head pan/tilt of a video/image (CSV)"),
        Command("depth", "kagami.perception.depthtool:main",
                "depth-camera tools: sim, play, realsense (publish frames), record, score (the body detector)"),)),
    Service("speech", "kagami.speech", 1, (
        Command("hear", "kagami.speech.cli:hear_main", "recognize the spoken commands of a WAV file (offline)"),
        Command("listen", "kagami.speech.cli:listen_main", "send microphone (or WAV file) audio to speech/audio"),)),
    Service("sync", "kagami.sync", 2),
    Service("retarget", "kagami.retarget", 3),
    Service("servo", "kagami.servo", 4, (
        Command("servo", "kagami.servo.cli:main", "servo tools (identify the position control units)"),)),
    Service("sim", "kagami.sim", 5, (Command("sim", "kagami.sim.cli:main", "sim tools"),)),
    Service("console", "kagami.console", 6),
)
"""Every service of the stack, in start order."""

TOOL_PACKAGES: tuple[ToolPackage, ...] = (
    ToolPackage("clip", (
        Command("retarget", "kagami.clip.cli:main", "retarget a whole BVH clip offline and print quality metrics"),)),
    ToolPackage("recorder", (
        Command("record", "kagami.recorder.cli:record_main", "record every stream to a rerun .rrd file"),
        Command("replay", "kagami.recorder.cli:replay_main", "feed a recording's human streams back into the stack"),
    )),
)


def service_names() -> tuple[str, ...]:
    return tuple(s.name for s in SERVICES)


def service(name: str) -> Service:
    """The registered service ``name``; KeyError naming the known ones otherwise."""
    for s in SERVICES:
        if s.name == name:
            return s
    raise KeyError(f"unknown service {name!r}; known: {', '.join(service_names())}")


def package_commands() -> dict[str, Command]:
    """Sub-commands provided by service and tool packages, by name (services first, in order)."""
    return {c.name: c for p in (*SERVICES, *TOOL_PACKAGES) for c in p.commands}


def local_endpoint(name: str, base_port: int = LOCAL_BASE_PORT) -> str:
    """Loopback endpoint service ``name`` listens on in the embedded stack."""
    return f"tcp/127.0.0.1:{base_port + service(name).port_index}"


def local_mesh(exclude: str | None = None, base_port: int = LOCAL_BASE_PORT) -> tuple[str, ...]:
    """Endpoints of every service of the embedded stack (to connect to), minus ``exclude``."""
    return tuple(local_endpoint(s.name, base_port) for s in SERVICES if s.name != exclude)
