"""Malformed and odd payloads for one input key (fault tests and ``bench/faults.py``, issue 18).

From a valid base message of the key's type, :func:`payloads` yields ``(payload, encoding, kind)``
cycling through the kinds the issue names: random bytes, truncated JSON, type-confused JSON,
another message's payload, wrong encodings, NaN/Inf, huge arrays, oversized (10 MB) payloads,
stale and future stamps, and sequence numbers going backwards. Whether a payload must be refused
by the codec is decided with the codec itself (:func:`must_fail`), so a test can require the
service to count exactly that many decode errors; the rest decode (a stale stamp is still a valid
message) and must be handled by the service without a crash.
"""

from __future__ import annotations

import json
import random
from collections.abc import Iterator, Sequence

from kagami.protocol import DecodeError, Message, decode, encode, encoding_string

KINDS = ("random", "truncated", "confused", "other", "encoding", "nonfinite", "huge", "oversized", "stamp",
         "seq_back")
OVERSIZED_BYTES = 10 * 1024 * 1024
"""The issue's 10 MB payload (beyond the codec's 1 MiB JSON and 16 MiB binary limits it is a
different stress: for JSON types a refusal by size, for binary ones a full parse attempt)."""
_WRONG = ["x", 1, -1, 1.5, None, True, [], {}, [1, "a"], {"a": 1}, 2**70, ""]
_NONFINITE = ["NaN", "Infinity", "-Infinity", "1e999"]
_ENCODINGS = ["application/cbor", "text/plain;charset=utf-16", "application/octet-stream",
              "application/json;kagami.Nope/1", "application/x-kagami-bin", "zenoh/bytes"]


def _json(base: Message) -> dict:
    return json.loads(encode(base)) if encoding_string(type(base)).startswith("application/json") else {}


def _confuse(doc: dict, rng: random.Random) -> dict:
    """One field (maybe nested one level) replaced by a value of another type."""
    if not doc:
        return {"header": rng.choice(_WRONG)}
    out = json.loads(json.dumps(doc))
    key = rng.choice(list(out))
    if isinstance(out[key], dict) and out[key] and rng.random() < 0.5:
        sub = rng.choice(list(out[key]))
        out[key][sub] = rng.choice(_WRONG)
    else:
        out[key] = rng.choice(_WRONG)
    return out


def _huge(doc: dict, rng: random.Random) -> bytes:
    """A list field (or a new one) of 100 000 entries."""
    out = dict(doc)
    lists = [k for k, v in out.items() if isinstance(v, list)]
    field = rng.choice(lists) if lists else "header"
    fill = rng.choice([0.0, "j", 1])
    out[field] = [fill] * 100_000
    return json.dumps(out).encode()


def _restamp(base: Message, rng: random.Random, seq: int | None = None) -> bytes:
    """The base message with a stale, zero or far-future stamp (or the given sequence number)."""
    header = getattr(base, "header", None)
    if header is None:
        return encode(base)
    import msgspec

    if seq is not None:
        new = msgspec.structs.replace(header, seq=seq)
    else:
        stamp = rng.choice([0, 1, header.stamp_ns // 2, header.stamp_ns + 3_600_000_000_000, 2**62])
        new = msgspec.structs.replace(header, stamp_ns=stamp, wall_ns=rng.choice([0, 2**62, header.wall_ns]))
    return encode(msgspec.structs.replace(base, header=new))


def payloads(base: Message, others: Sequence[Message], n: int, *, seed: int = 0,
             oversized_every: int = 500) -> Iterator[tuple[bytes, str | None, str]]:
    """``n`` payloads for the key ``base`` travels on (kinds in turn; one 10 MB payload every
    ``oversized_every``)."""
    rng = random.Random(seed)
    valid = encode(base)
    doc = _json(base)
    enc = encoding_string(type(base))
    seq_back = 10**9
    kinds = [k for k in KINDS if k != "oversized"]
    for i in range(n):
        kind = "oversized" if oversized_every and i % oversized_every == oversized_every - 1 else kinds[i % len(kinds)]
        if kind == "random":
            yield rng.randbytes(rng.randint(0, 512)), rng.choice([None, enc]), kind
        elif kind == "truncated":
            yield valid[:rng.randint(0, max(0, len(valid) - 1))], enc, kind
        elif kind == "confused":
            yield json.dumps(_confuse(doc, rng)).encode(), enc, kind
        elif kind == "other":
            other = rng.choice(list(others)) if others else base
            yield encode(other), rng.choice([None, encoding_string(type(other))]), kind
        elif kind == "encoding":
            body = valid.decode("latin-1").encode("utf-16") if rng.random() < 0.3 else valid
            yield body, rng.choice(_ENCODINGS), kind
        elif kind == "nonfinite":
            text = valid.decode("latin-1")
            digits = [j for j, c in enumerate(text) if c.isdigit() and (j == 0 or text[j - 1] in ":[, ")]
            j = rng.choice(digits) if digits else 0
            end = j
            while end < len(text) and (text[end].isdigit() or text[end] in ".-e+"):
                end += 1
            yield (text[:j] + rng.choice(_NONFINITE) + text[end:]).encode("latin-1"), enc, kind
        elif kind == "huge":
            yield _huge(doc, rng), enc, kind
        elif kind == "oversized":
            yield b"[" + b"0," * (OVERSIZED_BYTES // 2) + b"0]", rng.choice([None, enc]), kind
        elif kind == "stamp":
            yield _restamp(base, rng), enc, kind
        else:  # seq going backwards
            seq_back -= rng.randint(1, 1000)
            yield _restamp(base, rng, seq=seq_back), enc, kind


def must_fail(payload: bytes, message_type: type[Message], encoding: str | None) -> bool:
    """True when the codec refuses the payload (a subscriber must count a decode error)."""
    try:
        decode(payload, message_type, encoding=encoding)
    except DecodeError:
        return True
    return False
