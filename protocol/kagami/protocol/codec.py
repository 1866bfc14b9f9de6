"""Wire codec: every message in the encoding its type calls for, with a Zenoh encoding string
naming schema and version.

- JSON via msgspec, ``application/json;kagami.<Message>/<version>``: every message without a blob.
- Binary, ``application/x-kagami-binary;kagami.<Message>/<version>`` (:mod:`.binary`): a message
  that carries one large array (``Message.BLOB``, e.g. :class:`~.messages.DepthImage`). Such a
  message is never JSON-encoded: :func:`encode_json` refuses it and :func:`decode` rejects a JSON
  payload of it.

:func:`encode`, :func:`decode` and :func:`encoding_string` pick the encoding by message type, so a
caller (the runtime's publishers and subscribers) never chooses. Decoding validates everything
(types, shapes, required and unknown fields, NaN/Inf, size, a blob's byte count) and raises one
typed error, :class:`DecodeError`, whose message says what was wrong; callers count it and go on.
"""

from __future__ import annotations

import functools
from typing import TypeVar

import msgspec

from . import binary
from .errors import DecodeError, EncodeError
from .messages import BY_NAME, Message

__all__ = ["DecodeError", "EncodeError", "MAX_PAYLOAD_BYTES", "JSON_MIME", "decode", "decode_any", "encode",
           "encode_json", "encoding_string", "is_binary", "parse_encoding", "schema_id", "to_builtins"]

M = TypeVar("M", bound=Message)

MAX_PAYLOAD_BYTES = 1 << 20
"""JSON payloads above this size are rejected before parsing (1 MiB); binary payloads have their
own limit, :data:`kagami.protocol.binary.MAX_BINARY_PAYLOAD_BYTES` (16 MiB)."""

JSON_MIME = "application/json"

_ENCODER = msgspec.json.Encoder()


def schema_id(message_type: type[Message]) -> str:
    """Schema identifier carried in the Zenoh encoding, e.g. ``kagami.JointState/2``."""
    return f"kagami.{message_type.__name__}/{message_type.VERSION}"


def is_binary(message_type: type[Message]) -> bool:
    """True for a message that carries a blob and so travels in the binary encoding."""
    return message_type.BLOB is not None


def _mime(message_type: type[Message]) -> str:
    return binary.MIME if is_binary(message_type) else JSON_MIME


def encoding_string(message_type: type[Message]) -> str:
    """Full Zenoh encoding string, e.g. ``application/json;kagami.JointState/2`` or
    ``application/x-kagami-binary;kagami.DepthImage/1``."""
    return f"{_mime(message_type)};{schema_id(message_type)}"


def parse_encoding(encoding: str) -> str | None:
    """The schema id inside an encoding string, or None when it names none."""
    _, _, schema = str(encoding).partition(";")
    return schema or None


@functools.cache
def _decoder(message_type: type[Message]) -> msgspec.json.Decoder:
    return msgspec.json.Decoder(message_type)


def encode(message: Message) -> bytes:
    """The wire bytes of a message: binary for a message with a blob, JSON for every other."""
    if is_binary(type(message)):
        return binary.encode_binary(message, schema_id(type(message)))
    return encode_json(message)


def encode_json(message: Message) -> bytes:
    """Serialize a message to JSON bytes. Raises EncodeError for values JSON cannot carry and for a
    message with a blob (images never travel as JSON)."""
    mtype = type(message)
    if is_binary(mtype):
        raise EncodeError(f"{mtype.__name__} carries a blob ({mtype.BLOB!r}) and travels only in the binary "
                          f"encoding ({binary.MIME}): use encode()")
    try:
        return _ENCODER.encode(message)
    except (TypeError, ValueError, OverflowError) as exc:  # pragma: no cover - guarded by post_init
        raise EncodeError(f"cannot encode {mtype.__name__}: {exc}") from exc


def decode(payload: bytes | bytearray | memoryview, message_type: type[M], *, key: str = "",
           encoding: str | None = None, max_bytes: int | None = None) -> M:
    """Parse and validate ``payload`` as ``message_type`` in the encoding of that type.

    ``encoding`` (the sample's Zenoh encoding string), when it names a schema, must name this
    message type and version; a payload without a schema (a tool in another language) is
    accepted if it validates. An encoding naming the other wire format (JSON for a message with a
    blob, binary for a JSON message) is rejected. ``max_bytes``: default, the limit of the type's
    encoding (1 MiB JSON, 16 MiB binary).
    """
    name = message_type.__name__
    if encoding is not None:
        mime, _, schema = str(encoding).partition(";")
        if schema and schema != schema_id(message_type):
            raise DecodeError(name, f"encoding names schema {schema!r}, expected {schema_id(message_type)!r}", key)
        wire = _mime(message_type)
        if mime in (JSON_MIME, binary.MIME) and mime != wire:
            raise DecodeError(name, f"the sample is {mime}, but {name} travels only as {wire}", key)
    if is_binary(message_type):
        return binary.decode_binary(payload, message_type, schema_id(message_type), key=key,
                                    max_bytes=binary.MAX_BINARY_PAYLOAD_BYTES if max_bytes is None else max_bytes)
    return _decode_json(payload, message_type, key, MAX_PAYLOAD_BYTES if max_bytes is None else max_bytes)


def _decode_json(payload: bytes | bytearray | memoryview, message_type: type[M], key: str, max_bytes: int) -> M:
    name = message_type.__name__
    if len(payload) > max_bytes:
        raise DecodeError(name, f"payload of {len(payload)} bytes exceeds the {max_bytes}-byte limit", key)
    try:
        return _decoder(message_type).decode(payload)
    except msgspec.ValidationError as exc:
        raise DecodeError(name, str(exc), key) from None
    except msgspec.DecodeError as exc:
        hint = f" (a kagami binary payload; {name} travels as JSON)" if payload[:4] == binary.MAGIC else ""
        raise DecodeError(name, f"malformed JSON: {exc}{hint}", key) from None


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
    """Plain dict/list form of a message (for printing and tests); a blob is replaced by its summary
    (:meth:`Message.blob_summary`: size and a few statistics), never printed whole."""
    blob = type(message).BLOB
    if blob is None:
        return msgspec.to_builtins(message)
    return {f: message.blob_summary() if f == blob else msgspec.to_builtins(getattr(message, f))
            for f in message.__struct_fields__}
