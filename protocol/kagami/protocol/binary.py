"""The binary payload of a message with a blob (one large ``bytes`` field: an image, an audio chunk).

Zenoh encoding ``application/x-kagami-binary;kagami.<Message>/<version>``. Layout, every integer
little-endian (``protocol/README.md`` has the same table)::

    offset      size  field
    0           4     magic b"KGMB"
    4           1     format version of this layout (1)
    5           1     S: length of the schema id, 1..255
    6           2     reserved, zero
    8           4     M: length of the metadata section (uint32)
    12          4     B: length of the blob (uint32)
    16          S     schema id, ASCII, e.g. "kagami.DepthImage/1"
    16+S        M     metadata: the message's other fields as a JSON object, exactly as the JSON wire
                      format writes them, followed by 0-7 spaces so the blob starts at a multiple of 8
    16+S+M      B     the blob, raw (pixels: little-endian, row-major)

The payload is exactly ``16 + S + M + B`` bytes. Decoding validates as the JSON path does (types,
required and unknown fields, NaN/Inf, the message's own checks such as byte count against
dimensions) and raises :class:`DecodeError` for any problem.
"""

from __future__ import annotations

import struct
from typing import Any, TypeVar

import msgspec

from .errors import DecodeError, EncodeError
from .messages import Message

M = TypeVar("M", bound=Message)

MIME = "application/x-kagami-binary"
MAGIC = b"KGMB"
FORMAT_VERSION = 1
PREFIX = struct.Struct("<4sBBHII")
"""magic, format version, schema id length, reserved, metadata length, blob length (16 bytes)."""
ALIGN = 8
"""The blob starts at a multiple of this offset (metadata padded with spaces), for zero-copy readers."""
MAX_BINARY_PAYLOAD_BYTES = 16 << 20
"""Binary payloads above this size are rejected (16 MiB: a 1920x1080 float32 frame is 8.3 MB)."""
MAX_METADATA_BYTES = 64 << 10
"""The metadata section is small (header, dimensions, intrinsics): at most 64 KiB."""

_JSON = msgspec.json.Encoder()
_FIELDS = msgspec.json.Decoder(dict[str, Any])


def encode_binary(message: Message, schema: str) -> bytes:
    """The binary payload of ``message`` (``schema``: its schema id, e.g. ``kagami.DepthImage/1``)."""
    blob_field = type(message).BLOB
    if blob_field is None:
        raise EncodeError(f"{type(message).__name__} has no blob field; it travels as JSON")
    blob = getattr(message, blob_field)
    fields = {f: getattr(message, f) for f in message.__struct_fields__ if f != blob_field}
    try:
        meta = _JSON.encode(fields)
    except (TypeError, ValueError, OverflowError) as exc:  # pragma: no cover - guarded by post_init
        raise EncodeError(f"cannot encode {type(message).__name__}: {exc}") from exc
    sid = schema.encode("ascii")
    meta += b" " * (-(PREFIX.size + len(sid) + len(meta)) % ALIGN)
    size = PREFIX.size + len(sid) + len(meta) + len(blob)
    if size > MAX_BINARY_PAYLOAD_BYTES:
        raise EncodeError(f"{type(message).__name__} of {size} bytes exceeds the "
                          f"{MAX_BINARY_PAYLOAD_BYTES}-byte binary payload limit")
    return b"".join((PREFIX.pack(MAGIC, FORMAT_VERSION, len(sid), 0, len(meta), len(blob)), sid, meta, blob))


def decode_binary(payload: bytes | bytearray | memoryview, message_type: type[M], schema: str, *,
                  key: str = "", max_bytes: int = MAX_BINARY_PAYLOAD_BYTES) -> M:
    """Parse and validate a binary payload of ``message_type`` (whose schema id is ``schema``)."""
    name = message_type.__name__
    blob_field = message_type.BLOB
    if blob_field is None:
        raise DecodeError(name, f"{name} travels as JSON, not in the binary encoding", key)
    meta_at, blob_at = _layout(payload, name, schema, key, max_bytes)
    try:
        fields = _FIELDS.decode(payload[meta_at:blob_at])
    except msgspec.ValidationError as exc:  # not an object, or a number out of range (1e999)
        raise DecodeError(name, f"metadata section: {exc}", key) from None
    except msgspec.DecodeError as exc:
        raise DecodeError(name, f"malformed metadata JSON: {exc}", key) from None
    if blob_field in fields:
        raise DecodeError(name, f"the metadata must not hold the blob field {blob_field!r}", key)
    fields[blob_field] = bytes(payload[blob_at:])
    try:
        return msgspec.convert(fields, message_type)
    except msgspec.ValidationError as exc:
        raise DecodeError(name, str(exc), key) from None


def _layout(payload: bytes | bytearray | memoryview, name: str, schema: str, key: str,
            max_bytes: int) -> tuple[int, int]:
    """Check the fixed prefix and the schema id; the offsets of the metadata and of the blob."""
    n = len(payload)
    if n > max_bytes:
        raise DecodeError(name, f"payload of {n} bytes exceeds the {max_bytes}-byte limit", key)
    if n < PREFIX.size:
        raise DecodeError(name, f"truncated: {n} bytes, shorter than the {PREFIX.size}-byte binary prefix", key)
    magic, version, schema_len, reserved, meta_len, blob_len = PREFIX.unpack_from(payload)
    if magic != MAGIC:
        hint = f" (it looks like JSON: {name} travels only in the binary encoding)" if payload[:1] == b"{" else ""
        raise DecodeError(name, f"bad magic {bytes(magic)!r}, expected {MAGIC!r}{hint}", key)
    if version != FORMAT_VERSION:
        raise DecodeError(name, f"binary format version {version}; this reader knows version {FORMAT_VERSION}", key)
    if reserved:
        raise DecodeError(name, "reserved prefix bytes 6-7 must be zero", key)
    if meta_len > MAX_METADATA_BYTES:
        raise DecodeError(name, f"metadata section of {meta_len} bytes exceeds {MAX_METADATA_BYTES}", key)
    expected = PREFIX.size + schema_len + meta_len + blob_len
    if n != expected:
        what = "truncated" if n < expected else f"{n - expected} trailing byte(s)"
        raise DecodeError(name, f"{what}: the prefix announces {expected} bytes ({schema_len} schema id + "
                                f"{meta_len} metadata + {blob_len} blob after the {PREFIX.size}-byte prefix), "
                                f"the payload has {n}", key)
    meta_at = PREFIX.size + schema_len
    got = bytes(payload[PREFIX.size:meta_at]).decode("ascii", errors="replace")
    if got != schema:
        raise DecodeError(name, f"the payload holds {got!r}, expected {schema!r}", key)
    return meta_at, meta_at + meta_len
