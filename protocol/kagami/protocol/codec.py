"""Wire codec: JSON via msgspec, with a Zenoh encoding string naming schema and version.

The encoding of every payload is ``application/json;kagami.<Message>/<version>``. Decoding
validates everything (types, shapes, required and unknown fields, NaN/Inf, size) and raises one
typed error, :class:`DecodeError`, whose message says what was wrong; callers count it and go on.
"""

from __future__ import annotations

import functools
from typing import TypeVar

import msgspec

from .messages import BY_NAME, Message

M = TypeVar("M", bound=Message)

MAX_PAYLOAD_BYTES = 1 << 20
"""Payloads above this size are rejected before parsing (1 MiB)."""

_ENCODER = msgspec.json.Encoder()


class DecodeError(ValueError):
    """A payload that is not a valid message of the expected type."""

    def __init__(self, message_type: str, reason: str, key: str = "") -> None:
        where = f" on {key}" if key else ""
        super().__init__(f"invalid {message_type}{where}: {reason}")
        self.message_type = message_type
        self.reason = reason
        self.key = key


class EncodeError(ValueError):
    """A message that cannot be put on the wire (for example NaN in a field)."""


def schema_id(message_type: type[Message]) -> str:
    """Schema identifier carried in the Zenoh encoding, e.g. ``kagami.JointState/2``."""
    return f"kagami.{message_type.__name__}/{message_type.VERSION}"


def encoding_string(message_type: type[Message]) -> str:
    """Full Zenoh encoding string, e.g. ``application/json;kagami.JointState/2``."""
    return f"application/json;{schema_id(message_type)}"


def parse_encoding(encoding: str) -> str | None:
    """The schema id inside an encoding string, or None when it names none."""
    _, _, schema = str(encoding).partition(";")
    return schema or None


@functools.cache
def _decoder(message_type: type[Message]) -> msgspec.json.Decoder:
    return msgspec.json.Decoder(message_type)


def encode(message: Message) -> bytes:
    """Serialize a message to JSON bytes. Raises EncodeError for values JSON cannot carry."""
    try:
        return _ENCODER.encode(message)
    except (TypeError, ValueError, OverflowError) as exc:  # pragma: no cover - guarded by post_init
        raise EncodeError(f"cannot encode {type(message).__name__}: {exc}") from exc


def decode(payload: bytes | bytearray | memoryview, message_type: type[M], *, key: str = "",
           encoding: str | None = None, max_bytes: int = MAX_PAYLOAD_BYTES) -> M:
    """Parse and validate ``payload`` as ``message_type``.

    ``encoding`` (the sample's Zenoh encoding string), when it names a schema, must name this
    message type and version; a payload without a schema (a tool in another language) is
    accepted if it validates.
    """
    name = message_type.__name__
    if len(payload) > max_bytes:
        raise DecodeError(name, f"payload of {len(payload)} bytes exceeds the {max_bytes}-byte limit", key)
    if encoding is not None:
        schema = parse_encoding(encoding)
        if schema is not None and schema != schema_id(message_type):
            raise DecodeError(name, f"encoding names schema {schema!r}, expected {schema_id(message_type)!r}", key)
    try:
        return _decoder(message_type).decode(payload)
    except msgspec.ValidationError as exc:
        raise DecodeError(name, str(exc), key) from None
    except msgspec.DecodeError as exc:
        raise DecodeError(name, f"malformed JSON: {exc}", key) from None


def decode_any(payload: bytes, encoding: str, *, key: str = "") -> Message:
    """Decode a payload whose type is named by its encoding (used by ``kagami echo``)."""
    schema = parse_encoding(encoding)
    if schema is None or not schema.startswith("kagami."):
        raise DecodeError("message", f"encoding {encoding!r} names no kagami schema", key)
    name = schema.removeprefix("kagami.").split("/", 1)[0]
    if name not in BY_NAME:
        raise DecodeError(name, "unknown message type", key)
    return decode(payload, BY_NAME[name], key=key, encoding=encoding)


def to_builtins(message: Message) -> dict:
    """Plain dict/list form of a message (for printing and tests)."""
    return msgspec.to_builtins(message)
