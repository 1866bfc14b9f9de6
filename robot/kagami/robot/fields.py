"""Typed reads of parsed TOML values for the profile loader: every wrong type or unknown key is a
:class:`ProfileError` naming the file and the key."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .profile import ProfileError

REQUIRED: Any = ...
"""``default`` of :func:`get` for a key that must be present."""


def get(table: Mapping[str, Any], key: str, source: Path, kind: type | tuple[type, ...], default: Any = REQUIRED) -> Any:
    """``table[key]`` checked to be ``kind`` (an int is accepted as a float), or ``default``."""
    if key not in table:
        if default is REQUIRED:
            raise ProfileError(f"{source.name}: missing required key {key!r}")
        return default
    value = table[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind):
        raise ProfileError(f"{source.name}: {key!r} must be {getattr(kind, '__name__', kind)}, got {value!r}")
    return value


def floats(values: Any, what: str, source: Path) -> tuple[float, ...]:
    """A list of numbers as floats."""
    if not isinstance(values, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                               for v in values):
        raise ProfileError(f"{source.name}: {what} must be a list of numbers, got {values!r}")
    return tuple(float(v) for v in values)


def name_pairs(values: Any, what: str, source: Path) -> tuple[tuple[str, str], ...]:
    """A list of ``[name, name]`` pairs."""
    if not isinstance(values, list) or not all(isinstance(p, list) and len(p) == 2 and all(isinstance(s, str) for s in p)
                                               for p in values):
        raise ProfileError(f"{source.name}: {what} must be a list of [name, name] pairs")
    return tuple((a, b) for a, b in values)


def known(table: Mapping[str, Any], allowed: set[str], where: str, source: Path) -> None:
    """A typo in a key must not silently switch a setting off: unknown keys are an error."""
    unknown = set(table) - allowed
    if unknown:
        raise ProfileError(f"{source.name}: unknown key(s) in {where}: {', '.join(sorted(unknown))} "
                           f"(known: {', '.join(sorted(allowed))})")
