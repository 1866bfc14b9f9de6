"""JSON Schema of every message, generated from the types (checked in under ``protocol/schemas``).

A message with a blob (binary encoding) gets the schema of its *metadata section*, the JSON object
between the binary prefix and the blob: the blob field is left out of its properties and described
under ``x-kagami-blob`` (field name, what the bytes are, where they travel)."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec

from . import binary
from .codec import schema_id
from .messages import BY_NAME, MESSAGE_TYPES, Message

SCHEMA_DIR = Path(__file__).resolve().parents[2] / "schemas"
"""``protocol/schemas`` in a source checkout."""


def json_schema(message_type: type[Message]) -> dict:
    """JSON Schema (2020-12) of one message type, with its schema id as ``$id``."""
    schema = msgspec.json.schema(message_type)
    if message_type.BLOB is not None:
        schema = _metadata_schema(message_type, schema)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": schema_id(message_type), **schema}


def _metadata_schema(message_type: type[Message], schema: dict) -> dict:
    """The schema of a binary message's metadata section: the blob field moved to ``x-kagami-blob``."""
    own = schema["$defs"][message_type.__name__]
    blob = own["properties"].pop(message_type.BLOB)
    own["required"] = [f for f in own["required"] if f != message_type.BLOB]
    own["x-kagami-blob"] = {
        "field": message_type.BLOB, "description": blob.get("description", ""),
        "wire": f"{binary.MIME}: the raw bytes after this metadata section, not a JSON field "
                "(layout: protocol/README.md, Binary wire format)"}
    return schema


def render(message_type: type[Message]) -> str:
    return json.dumps(json_schema(message_type), indent=2, sort_keys=True) + "\n"


def lookup(name: str) -> type[Message]:
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown message {name!r}; known: {', '.join(BY_NAME)}") from None


def write_all(directory: Path = SCHEMA_DIR) -> list[Path]:
    """Regenerate every schema file; returns the paths written."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for t in MESSAGE_TYPES:
        path = directory / f"{t.__name__}.json"
        path.write_text(render(t))
        written.append(path)
    return written
