"""AudioChunk: 16 kHz mono int16 audio in the binary encoding, validated on both ends."""

from __future__ import annotations

import json
import struct

import msgspec
import pytest

from kagami import protocol as p
from kagami.protocol.binary import decode_binary, encode_binary

H = p.Header(source="mic", seq=3, stamp_ns=10, wall_ns=20)
SAMPLES = bytes(range(256)) * 5  # 640 samples


def chunk(**kw) -> p.AudioChunk:
    return p.AudioChunk(**{"header": H, "sample_rate": 16000, "start_sample": 320, "samples": SAMPLES, **kw})


def test_round_trip_in_the_binary_encoding() -> None:
    c = chunk(stream="take1.wav", end=True)
    payload = p.encode(c)
    assert payload[:4] == b"KGMB" and payload.endswith(SAMPLES)
    assert p.is_binary(p.AudioChunk)
    assert p.decode(payload, p.AudioChunk) == c
    assert c.n_samples == 640 and c.duration_s == pytest.approx(0.04)
    assert c.blob_summary() == {"bytes": 1280, "samples": 640, "seconds": 0.04, "peak": max(
        abs(int.from_bytes(SAMPLES[i:i + 2], "little", signed=True)) for i in range(0, 1280, 2))}


@pytest.mark.parametrize("kw, match", [
    ({"sample_rate": 44100}, "sample_rate 44100 Hz"),
    ({"sample_rate": 8000}, "16000 Hz mono"),
    ({"samples": b"\x00\x01\x02"}, "not a whole number of int16 samples"),
    ({"samples": b""}, "1..16000 samples"),
    ({"samples": bytes(2 * 16001)}, "1..16000 samples"),
    ({"start_sample": -1}, ">= 0"),
])
def test_bad_chunks_are_refused_at_construction_and_decoding(kw, match) -> None:
    if "start_sample" not in kw:  # msgspec checks Meta ranges when decoding, __post_init__ the rest always
        with pytest.raises(ValueError, match=match):
            chunk(**kw)
    fields = {"header": msgspec.to_builtins(H), "sample_rate": 16000, "start_sample": 320, "stream": "microphone",
              "end": False}
    fields.update({k: v for k, v in kw.items() if k != "samples"})
    with pytest.raises(p.DecodeError, match=match):
        p.decode(_payload(fields, kw.get("samples", SAMPLES)), p.AudioChunk)


def _payload(fields: dict, blob: bytes) -> bytes:
    """A binary AudioChunk payload written by hand (the layout of protocol/README.md)."""
    sid = p.schema_id(p.AudioChunk).encode()
    meta = json.dumps(fields).encode()
    meta += b" " * (-(16 + len(sid) + len(meta)) % 8)
    return struct.pack("<4sBBHII", b"KGMB", 1, len(sid), 0, len(meta), len(blob)) + sid + meta + blob


def test_an_empty_end_of_stream_chunk_is_allowed() -> None:
    c = chunk(samples=b"", end=True)
    assert p.decode(p.encode(c), p.AudioChunk).end


def test_a_truncated_chunk_is_a_decode_error() -> None:
    payload = p.encode(chunk())
    with pytest.raises(p.DecodeError, match="truncated"):
        p.decode(payload[:-7], p.AudioChunk)
    with pytest.raises(p.DecodeError):
        decode_binary(payload[:10], p.AudioChunk, p.schema_id(p.AudioChunk))


def test_speech_command_v2_defaults_keep_typed_commands_as_before() -> None:
    c = p.SpeechCommand(header=H, text="stop", command=p.StopSpec())
    assert c.spoken is False and c.confidence == 1.0
    assert p.decode(p.encode(c), p.SpeechCommand) == c
    assert p.schema_id(p.SpeechCommand) == "kagami.SpeechCommand/2"
    spoken = p.SpeechCommand(header=H, text="stop", command=p.StopSpec(), spoken=True, confidence=0.8)
    assert p.decode(p.encode(spoken), p.SpeechCommand).confidence == 0.8
    with pytest.raises(p.DecodeError, match="<= 1.0"):
        p.decode(p.encode(spoken).replace(b'"confidence":0.8', b'"confidence":1.5'), p.SpeechCommand)
