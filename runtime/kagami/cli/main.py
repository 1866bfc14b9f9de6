"""The ``kagami`` command: run the stack and talk to it.

Built-in commands live in this package (``up``, ``echo``, ``say``, ``status``, ``schema``,
``keys``); the others are provided by service packages and looked up in :data:`PLUGINS`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence

PLUGINS: dict[str, tuple[str, str]] = {
    "headpose": ("kagami.perception.cli:headpose_main", "offline head pan/tilt of a video file (CSV)"),
    "retarget": ("kagami.clip.cli:main", "retarget a whole BVH clip offline and print quality metrics"),
    "servo": ("kagami.servo.cli:main", "servo tools (identify the position control units)"),
    "sim": ("kagami.sim.cli:main", "sim tools"),
    "record": ("kagami.recorder.cli:record_main", "record every stream to a rerun .rrd file"),
    "replay": ("kagami.recorder.cli:replay_main", "feed a recording's human streams back into the stack"),
}
"""Sub-commands provided by service distributions: name -> ("module:function", help)."""

BUILTINS: dict[str, tuple[str, str]] = {
    "up": ("kagami.cli.up:main", "start the whole local stack (every service its own process)"),
    "echo": ("kagami.cli.tools:echo_main", "print decoded messages of a key, one JSON per line"),
    "say": ("kagami.cli.tools:say_main", "publish an utterance (a typed speech command)"),
    "status": ("kagami.cli.tools:status_main", "list alive services with their rates and error counts"),
    "schema": ("kagami.cli.tools:schema_main", "print the JSON Schema of a message (or --write all)"),
    "keys": ("kagami.cli.tools:keys_main", "list every key expression (or --markdown)"),
}


def _load(target: str) -> Callable[[list[str]], int]:
    module, _, func = target.partition(":")
    return getattr(importlib.import_module(module), func)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = {**BUILTINS, **PLUGINS}
    if not argv or argv[0] in ("-h", "--help"):
        parser = argparse.ArgumentParser(prog="kagami", description="Kagami: drive a humanoid robot with your body, "
                                         "head and voice. Run `kagami COMMAND --help` for a command's options.")
        sub = parser.add_subparsers(title="commands", metavar="COMMAND")
        for name, (_, help_text) in commands.items():
            sub.add_parser(name, help=help_text)
        parser.print_help()
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in commands:
        print(f"kagami: unknown command {name!r}; commands: {', '.join(commands)}", file=sys.stderr)
        return 2
    target = commands[name][0]
    try:
        func = _load(target)
    except (ImportError, AttributeError) as exc:
        print(f"kagami {name}: not available in this installation ({target}: {exc}). "
              "It may belong to a part that has not landed yet.", file=sys.stderr)
        return 3
    try:
        return int(func(rest) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
