"""The ``kagami`` command: run the stack and talk to it.

Built-in commands live in this package (``up``, ``echo``, ``say``, ``status``, ``schema``,
``keys``, ``certs``, ``acl``); the others are provided by service and tool packages, listed in
:mod:`kagami.runtime.registry`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence

from kagami.runtime.registry import Command, package_commands

BUILTINS: tuple[Command, ...] = (
    Command("up", "kagami.cli.up:main", "start the whole local stack (every service its own process)"),
    Command("echo", "kagami.cli.tools:echo_main", "print decoded messages of a key, one JSON per line"),
    Command("say", "kagami.cli.tools:say_main", "publish an utterance (a typed speech command)"),
    Command("status", "kagami.cli.tools:status_main", "list alive services with their rates and error counts"),
    Command("schema", "kagami.cli.tools:schema_main", "print the JSON Schema of a message (or --write all)"),
    Command("keys", "kagami.cli.tools:keys_main", "list every key expression (or --markdown)"),
    Command("certs", "kagami.cli.trust:certs_main", "make a local CA, certificates and passwords (credentials DIR)"),
    Command("acl", "kagami.cli.trust:acl_main", "print the access control generated from the key table"),
)


def _load(target: str) -> Callable[[list[str]], int]:
    module, _, func = target.partition(":")
    return getattr(importlib.import_module(module), func)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = {c.name: c for c in (*BUILTINS, *package_commands().values())}
    if not argv or argv[0] in ("-h", "--help"):
        parser = argparse.ArgumentParser(prog="kagami", description="Kagami: drive a humanoid robot with your body, "
                                         "head and voice. Run `kagami COMMAND --help` for a command's options.")
        sub = parser.add_subparsers(title="commands", metavar="COMMAND")
        for command in commands.values():
            sub.add_parser(command.name, help=command.help)
        parser.print_help()
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in commands:
        print(f"kagami: unknown command {name!r}; commands: {', '.join(commands)}", file=sys.stderr)
        return 2
    target = commands[name].target
    try:
        func = _load(target)
    except (ImportError, AttributeError) as exc:
        print(f"kagami {name}: not available in this installation ({target}: {exc})", file=sys.stderr)
        return 1
    try:
        return int(func(rest) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
