"""Typed configuration: frozen dataclasses with defaults, overridable by environment and flags.

Every field of a config dataclass becomes a command-line flag ``--field-name`` and an environment
variable ``<PREFIX>_FIELD_NAME``. Precedence: flag > environment > default. Field docs come from
``field(metadata={"help": ...})``. A field made with :func:`nest` holds a whole nested config
whose fields are options of the same names (a core's settings inside its service's config); a
field whose metadata says ``internal`` is not an option (the service sets it itself).
Supported field types: str, int, float, bool, Path, tuples of str/float/int (comma-separated),
``Literal[...]`` and ``X | None``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

from kagami.protocol import DEFAULT_ROBOT

C = TypeVar("C")


def opt(default: Any, help: str, **kw: Any) -> Any:
    """A config field with a default and a help text."""
    if isinstance(default, (list, dict, set)):
        raise TypeError("use a tuple for sequence defaults (configs are frozen)")
    return field(default=default, metadata={"help": help, **kw})


def nest(cls: type) -> Any:
    """A config field holding a whole config ``cls`` (e.g. a core's settings inside its service's
    config) whose fields are options of the enclosing config: same flag and environment names (no
    prefix), same help group. Their defaults and help come from ``cls`` itself."""
    return field(default_factory=cls, metadata={"flatten": True, "inline": True})


@dataclass(frozen=True)
class ZenohConfig:
    """How a process joins the Zenoh network."""

    mode: Literal["peer", "client"] = opt("peer", "Zenoh mode: peer (embedded stack) or client (through a router)")
    connect: tuple[str, ...] = opt((), "endpoints to connect to, comma-separated (default: the embedded stack's "
                                        "loopback endpoints; for a router: tcp/HOST:7447)")
    listen: tuple[str, ...] = opt((), "endpoints to listen on (default: this service's loopback port in peer mode)")
    multicast: bool = opt(False, "enable multicast scouting (off by default)")
    lease_ms: int = opt(3000, "transport lease: how fast a hung peer is noticed")
    zenoh_config: str = opt("", "a Zenoh JSON5 config file applied before the options above")
    credentials: str = opt("", "credentials directory made by `kagami certs` (this principal's password; with its "
                               "ca.pem, mutual TLS): only ca.pem and <dir>/<user>/ are read")
    user: str = opt("", "Zenoh username = access-control principal (default: the service's name; "
                        "tools: operator, recorder or camera)")
    password_file: str = opt("", "file holding the Zenoh password (default with --credentials: <dir>/<user>/password)")
    password: str = opt("", "Zenoh password (prefer KAGAMI_PASSWORD or a file: a flag shows in the process list)")


@dataclass(frozen=True)
class CommonConfig:
    """Options every Kagami process has."""

    robot: str = opt(DEFAULT_ROBOT, "robot namespace of every key: kagami/<robot>/...")
    service_id: str = opt("", "service id in headers, health and liveliness (default: the service name)")
    log_level: Literal["debug", "info", "warning", "error"] = opt("info", "log level")
    log_format: Literal["text", "json"] = opt("text", "log line format")
    health_hz: float = opt(1.0, "ServiceHealth publication rate")
    zenoh: ZenohConfig = field(default_factory=ZenohConfig, metadata={"flatten": True})


def profile_opt(help: str) -> Any:
    """A service's ``--profile`` option (robot profile: a name or a .toml path): empty by default,
    meaning the ``--robot`` namespace's profile (filled in by :func:`resolve_defaults`)."""
    return opt("", f"{help} (default: the --robot namespace)", default_from="robot")


def resolve_defaults(cfg: C, common: CommonConfig) -> C:
    """``cfg`` with each option left empty that defaults from a common option (``default_from``,
    e.g. ``--profile`` from ``--robot``) set to that option's value: an explicit value wins."""
    filled = {}
    for f in dataclasses.fields(cfg):  # type: ignore[arg-type]
        source = f.metadata.get("default_from")
        if source and not getattr(cfg, f.name):
            filled[f.name] = getattr(common, source)
    return dataclasses.replace(cfg, **filled) if filled else cfg  # type: ignore[type-var]


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _unwrap_optional(tp: Any) -> tuple[Any, bool]:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return tp, False


def _converter(tp: Any):  # noqa: ANN202 - returns a parser for one field type
    tp, optional = _unwrap_optional(tp)
    origin = typing.get_origin(tp)
    if origin is Literal:
        choices = typing.get_args(tp)

        def parse_choice(text: str) -> Any:
            for c in choices:
                if str(c) == text:
                    return c
            raise argparse.ArgumentTypeError(f"{text!r} is not one of {', '.join(map(str, choices))}")
        base = parse_choice
    elif origin is tuple:
        item = typing.get_args(tp)[0]
        item_parse = _converter(item)

        def parse_tuple(text: str) -> tuple:
            return tuple(item_parse(p.strip()) for p in text.split(",") if p.strip())
        base = parse_tuple
    elif tp is bool:
        def parse_bool(text: str) -> bool:
            low = text.strip().lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise argparse.ArgumentTypeError(f"{text!r} is not a boolean (true/false)")
        base = parse_bool
    elif tp in (int, float, str, Path):
        def parse_scalar(text: str, _tp: Any = tp) -> Any:
            try:
                return _tp(text)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{text!r} is not a valid {_tp.__name__}") from None
        base = parse_scalar
    else:
        raise TypeError(f"unsupported config field type {tp!r}")
    if not optional:
        return base

    def parse_optional(text: str) -> Any:
        return None if text.strip().lower() in ("", "none") else base(text)
    return parse_optional


def _fields(cls: type) -> list[dataclasses.Field]:
    """The fields of ``cls`` that are options (with their resolved types): ``internal`` ones are not."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.metadata.get("internal"):
            continue
        f.type = hints[f.name]
        out.append(f)
    return out


def _nested(f: dataclasses.Field) -> bool:
    return dataclasses.is_dataclass(f.type)


def _child_prefix(f: dataclasses.Field, prefix: str) -> str:
    """Flag prefix of a nested config: none when the field is marked ``flatten``."""
    return prefix if f.metadata.get("flatten") else f"{prefix}{f.name}_"


def add_arguments(parser: argparse.ArgumentParser, cls: type, *, group: str | None = None, prefix: str = "") -> None:
    """Add one flag per field of the dataclass ``cls`` (nested dataclasses flatten with a prefix, in
    a group of their own unless :func:`nest`-ed)."""
    _add_fields(parser, parser.add_argument_group(group) if group else parser, cls, prefix)


def _add_fields(parser: argparse.ArgumentParser, target: Any, cls: type, prefix: str) -> None:
    for f in _fields(cls):
        if _nested(f):
            if f.metadata.get("inline"):
                _add_fields(parser, target, f.type, prefix)
            else:
                add_arguments(parser, f.type, group=f"{f.name} options", prefix=_child_prefix(f, prefix))
            continue
        name = prefix + f.name
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        help_text = f.metadata.get("help", "")
        target.add_argument(_flag(name), dest=name, type=_converter(f.type), default=None,
                            metavar=f.name.upper(), help=f"{help_text} [default: {shown!r}]")


def build(cls: type[C], args: argparse.Namespace | None, env: typing.Mapping[str, str], env_prefix: str,
          prefix: str = "") -> C:
    """Instantiate ``cls`` from parsed flags, then environment, then defaults."""
    values: dict[str, Any] = {}
    for f in _fields(cls):
        name = prefix + f.name
        if _nested(f):
            values[f.name] = build(f.type, args, env, env_prefix, prefix=_child_prefix(f, prefix))
            continue
        flag_value = getattr(args, name, None) if args is not None else None
        env_name = f"{env_prefix}_{name}".upper()
        if flag_value is not None:
            values[f.name] = flag_value
        elif env_name in env:
            try:
                values[f.name] = _converter(f.type)(env[env_name])
            except argparse.ArgumentTypeError as exc:
                raise SystemExit(f"error: environment variable {env_name}: {exc}") from None
    return cls(**values)


def env_names(cls: type, env_prefix: str, prefix: str = "") -> list[str]:
    """Environment variable names a config class reads (for docs)."""
    out = []
    for f in _fields(cls):
        if _nested(f):
            out += env_names(f.type, env_prefix, prefix=_child_prefix(f, prefix))
        else:
            out.append(f"{env_prefix}_{prefix}{f.name}".upper())
    return out


def parse(cls: type[C], argv: list[str] | None = None, *, prog: str = "", description: str = "",
          env: typing.Mapping[str, str] | None = None, env_prefix: str = "KAGAMI") -> C:
    """Parse a config dataclass from ``argv`` and the environment (``--help`` lists every option)."""
    parser = argparse.ArgumentParser(prog=prog or None, description=description)
    add_arguments(parser, cls)
    args = parser.parse_args(argv)
    return build(cls, args, os.environ if env is None else env, env_prefix)
