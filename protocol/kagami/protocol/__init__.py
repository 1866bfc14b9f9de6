"""Kagami protocol: message types, key expressions and the wire codec.

The only place messages and keys are defined; every service imports them from here.
"""

from .codec import (DecodeError, EncodeError, decode, decode_any, encode, encode_json, encoding_string, is_binary,
                    schema_id)
from .keys import DEFAULT_ROBOT, TOPICS, Topic, alive_key, alive_prefix, health_key, key, resolve, topic_for_key
from .messages import *  # noqa: F401,F403
from .messages import __all__ as _message_names

__all__ = [
    "DecodeError", "EncodeError", "decode", "decode_any", "encode", "encode_json", "encoding_string", "is_binary",
    "schema_id",
    "DEFAULT_ROBOT", "TOPICS", "Topic", "alive_key", "alive_prefix", "health_key", "key", "resolve",
    "topic_for_key", *_message_names,
]
