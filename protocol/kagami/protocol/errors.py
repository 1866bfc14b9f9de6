"""The two errors of the wire codec (one module, so the JSON and binary codecs share them)."""

from __future__ import annotations


class DecodeError(ValueError):
    """A payload that is not a valid message of the expected type."""

    def __init__(self, message_type: str, reason: str, key: str = "") -> None:
        where = f" on {key}" if key else ""
        super().__init__(f"invalid {message_type}{where}: {reason}")
        self.message_type = message_type
        self.reason = reason
        self.key = key


class EncodeError(ValueError):
    """A message that cannot be put on the wire (for example NaN in a field, or too large)."""
