"""Round trip and malformed input for every JSON message type."""

from __future__ import annotations

import json

import msgspec
import pytest

from kagami import protocol as p
from kagami.protocol.codec import MAX_PAYLOAD_BYTES
from kagami.protocol.examples import example

ALL = [t for t in p.MESSAGE_TYPES if not p.is_binary(t)]
"""Every message of the JSON wire format (a message with a blob: tests/protocol/test_binary.py)."""


def ids(t: type) -> str:
    return t.__name__


@pytest.mark.parametrize("mtype", ALL, ids=ids)
def test_round_trip(mtype: type[p.Message]) -> None:
    msg = example(mtype)
    data = p.encode(msg)
    back = p.decode(data, mtype, encoding=p.encoding_string(mtype))
    assert back == msg
    assert p.encode(back) == data
    json.loads(data)  # plain JSON, readable without Python


@pytest.mark.parametrize("mtype", ALL, ids=ids)
def test_decode_any_by_encoding(mtype: type[p.Message]) -> None:
    msg = example(mtype)
    assert p.decode_any(p.encode(msg), p.encoding_string(mtype)) == msg


def _as_dict(mtype: type[p.Message]) -> dict:
    return json.loads(p.encode(example(mtype)))


@pytest.mark.parametrize("mtype", ALL, ids=ids)
def test_unknown_field_rejected(mtype: type[p.Message]) -> None:
    d = _as_dict(mtype)
    d["surprise"] = 1
    with pytest.raises(p.DecodeError, match="surprise"):
        p.decode(json.dumps(d).encode(), mtype)


@pytest.mark.parametrize("mtype", ALL, ids=ids)
def test_missing_header_rejected(mtype: type[p.Message]) -> None:
    d = _as_dict(mtype)
    del d["header"]
    with pytest.raises(p.DecodeError, match="header"):
        p.decode(json.dumps(d).encode(), mtype)


@pytest.mark.parametrize("mtype", ALL, ids=ids)
def test_wrong_type_rejected(mtype: type[p.Message]) -> None:
    d = _as_dict(mtype)
    d["header"]["seq"] = "seven"
    with pytest.raises(p.DecodeError, match=r"\$\.header\.seq"):
        p.decode(json.dumps(d).encode(), mtype)


@pytest.mark.parametrize("mtype", ALL, ids=ids)
def test_garbage_and_oversize_rejected(mtype: type[p.Message]) -> None:
    with pytest.raises(p.DecodeError, match="malformed JSON"):
        p.decode(b"\x00\xffnot json", mtype)
    with pytest.raises(p.DecodeError, match="exceeds"):
        p.decode(b" " * (MAX_PAYLOAD_BYTES + 1), mtype)
    with pytest.raises(p.DecodeError, match="expected"):
        p.decode(p.encode(example(mtype)), mtype, encoding="application/json;kagami.Other/1")


def _float_paths(obj, path=()):
    """Paths to every float leaf in a decoded JSON object."""
    if isinstance(obj, float):
        yield path
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _float_paths(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _float_paths(v, (*path, i))


@pytest.mark.parametrize("mtype", ALL, ids=ids)
@pytest.mark.parametrize("bad", [float("nan"), float("inf")], ids=["nan", "inf"])
def test_non_finite_rejected_everywhere(mtype: type[p.Message], bad: float) -> None:
    base = _as_dict(mtype)
    paths = list(_float_paths(base))
    if not paths:
        pytest.skip(f"{mtype.__name__} has no float fields")
    for path in paths:
        d = json.loads(json.dumps(base))
        target = d
        for k in path[:-1]:
            target = target[k]
        target[path[-1]] = bad
        # JSON has no NaN: a tool that writes the usual non-standard tokens must be rejected
        payload = json.dumps(d).encode()
        with pytest.raises(p.DecodeError):
            p.decode(payload, mtype)
        # and the Python constructors refuse to build such a message
        with pytest.raises((ValueError, msgspec.ValidationError)):
            msgspec.convert(d, mtype)


def test_shape_mismatch_rejected() -> None:
    d = _as_dict(p.JointState)
    d["q"] = [0.0]
    with pytest.raises(p.DecodeError, match="length mismatch"):
        p.decode(json.dumps(d).encode(), p.JointState)
    d = _as_dict(p.BodyKeypoints)
    d["points"][0] = [0.0, 1.0]
    with pytest.raises(p.DecodeError, match="length >= 3"):
        p.decode(json.dumps(d).encode(), p.BodyKeypoints)
    d = _as_dict(p.BodyKeypoints)
    d["names"] = ["head", "head"]
    with pytest.raises(p.DecodeError, match="repeat"):
        p.decode(json.dumps(d).encode(), p.BodyKeypoints)
    d = _as_dict(p.BodyKeypoints)
    d["confidence"][0] = 1.5
    with pytest.raises(p.DecodeError, match="<= 1.0"):
        p.decode(json.dumps(d).encode(), p.BodyKeypoints)


def test_unknown_speech_command_kind_rejected() -> None:
    d = _as_dict(p.SpeechCommand)
    d["command"] = {"kind": "dance"}
    with pytest.raises(p.DecodeError, match="dance"):
        p.decode(json.dumps(d).encode(), p.SpeechCommand)


def test_constructor_validates() -> None:
    h = example(p.HeadPose).header
    with pytest.raises(ValueError, match="finite"):
        p.HeadPose(header=h, pan=float("nan"), tilt=0.0)
    with pytest.raises(ValueError, match="length mismatch"):
        p.JointCommand(header=h, names=["a", "b"], position=[0.0])


def test_header_trace_keeps_origin() -> None:
    h = example(p.HeadPose).header
    assert h.trace() == h.origin
    fresh = p.Header(source="perception", seq=1, stamp_ns=5, wall_ns=6)
    assert fresh.trace() == p.Trace("perception", 1, 5, 6)


def test_decode_any_rejects_unknown_schema() -> None:
    with pytest.raises(p.DecodeError, match="no kagami schema"):
        p.decode_any(b"{}", "application/json")
    with pytest.raises(p.DecodeError, match="unknown message type"):
        p.decode_any(b"{}", "application/json;kagami.Nope/1")
