"""The binary wire format (messages with a blob) and DepthImage: round trips, the documented
layout read and written independently of the codec, and every rejection as a clear DecodeError."""

from __future__ import annotations

import json
import struct

import msgspec
import numpy as np
import pytest

from kagami import protocol as p
from kagami.protocol import binary, pixels, schema
from kagami.protocol.codec import to_builtins
from kagami.protocol.examples import example

H = p.Header(source="camera", seq=4, stamp_ns=10, wall_ns=20)
K = {"fx": 290.0, "fy": 290.0, "cx": 159.5, "cy": 119.5}
ENC = p.encoding_string(p.DepthImage)


def mm_frame(h: int = 240, w: int = 320) -> np.ndarray:
    rng = np.random.default_rng(1)
    depth = rng.integers(500, 6000, size=(h, w), dtype=np.uint16)
    depth[::7, ::5] = 0  # no return
    return depth


def m_frame(h: int = 240, w: int = 320) -> np.ndarray:
    depth = (mm_frame(h, w) / 1000.0).astype(np.float32)
    depth[depth == 0] = np.nan
    return depth


def payload(meta: dict | list | bytes, blob: bytes, *, magic: bytes = b"KGMB", version: int = 1,
            reserved: int = 0, sid: bytes = b"kagami.DepthImage/1") -> bytes:
    """A binary payload written from protocol/README.md's table, not by the codec (``meta``: the
    metadata object, or its raw bytes)."""
    m = meta if isinstance(meta, bytes) else json.dumps(meta).encode()
    return struct.pack("<4sBBHII", magic, version, len(sid), reserved, len(m), len(blob)) + sid + m + blob


def meta(**over: object) -> dict:
    d = {"header": {"source": "camera", "seq": 4, "stamp_ns": 10, "wall_ns": 20, "origin": None},
         "width": 4, "height": 3, "encoding": "16UC1", **K, "frame": "depth_camera"}
    return {**d, **over}


BLOB = bytes(range(24))  # 4 x 3 uint16


@pytest.mark.parametrize("make", [mm_frame, m_frame], ids=["16UC1", "32FC1"])
def test_round_trip_both_encodings(make) -> None:
    array = make()
    img = p.DepthImage.from_array(H, array, **K)
    assert (img.width, img.height) == (320, 240) and img.encoding == {np.uint16: "16UC1", np.float32: "32FC1"}[array.dtype.type]
    data = p.encode(img)
    back = p.decode(data, p.DepthImage, encoding=ENC)
    assert back == img
    out = np.asarray(back.to_array())
    assert out.dtype == array.dtype and out.shape == array.shape
    np.testing.assert_array_equal(out, array)  # NaN (no return) survives in place
    assert p.decode_any(data, ENC) == img
    assert ENC == "application/x-kagami-binary;kagami.DepthImage/1"


def test_layout_matches_the_readme() -> None:
    img = p.DepthImage.from_array(H, mm_frame(), **K)
    data = p.encode(img)
    magic, version, s, reserved, m, b = struct.unpack_from("<4sBBHII", data)
    assert (magic, version, reserved) == (b"KGMB", 1, 0)
    assert data[16:16 + s] == b"kagami.DepthImage/1"
    assert len(data) == 16 + s + m + b and b == 320 * 240 * 2
    assert (16 + s + m) % 8 == 0, "the blob starts at a multiple of 8"
    fields = json.loads(data[16 + s:16 + s + m])
    assert "data" not in fields and fields["width"] == 320 and fields["encoding"] == "16UC1"
    assert data[16 + s + m:] == mm_frame().astype("<u2").tobytes()
    # and a payload written from the table decodes
    assert p.decode(payload(meta(), BLOB), p.DepthImage).to_array().tolist()[1] == [2312, 2826, 3340, 3854]  # bytes 8..15, little-endian


def test_json_is_refused_both_ways() -> None:
    img = example(p.DepthImage)
    with pytest.raises(p.EncodeError, match="only in the binary encoding"):
        p.encode_json(img)
    as_json = msgspec.json.encode(img)  # what a careless tool would send (base64 pixels)
    with pytest.raises(p.DecodeError, match="travels only as application/x-kagami-binary"):
        p.decode(as_json, p.DepthImage, encoding="application/json;kagami.DepthImage/1")
    with pytest.raises(p.DecodeError, match="looks like JSON"):
        p.decode(as_json, p.DepthImage)
    with pytest.raises(p.DecodeError, match="travels only as application/json"):
        p.decode(p.encode(example(p.HeadPose)), p.HeadPose, encoding="application/x-kagami-binary;kagami.HeadPose/1")


REJECTED = {
    "truncated": (lambda d: d[:-1], "truncated: the prefix announces"),
    "truncated prefix": (lambda d: d[:10], "shorter than the 16-byte binary prefix"),
    "empty": (lambda d: b"", "shorter than the 16-byte binary prefix"),
    "trailing bytes": (lambda d: d + b"\0\0", "2 trailing byte"),
    "bad magic": (lambda d: b"PNG!" + d[4:], "bad magic b'PNG!'"),
    "bad version": (lambda d: d[:4] + b"\x02" + d[5:], "format version 2; this reader knows version 1"),
    "reserved bytes": (lambda d: d[:6] + b"\x01\x00" + d[8:], "reserved"),
    "other schema": (lambda d: payload(meta(), BLOB, sid=b"kagami.DepthImage/9"), "holds 'kagami.DepthImage/9'"),
    "byte count vs dimensions": (lambda d: payload(meta(width=5), BLOB), "data holds 24 bytes; a 16UC1 image of 5x3 needs 30"),
    "byte count vs encoding": (lambda d: payload(meta(encoding="32FC1"), BLOB), "a 32FC1 image of 4x3 needs 48"),
    "unknown encoding": (lambda d: payload(meta(encoding="mono8"), BLOB), "mono8"),
    "zero width": (lambda d: payload(meta(width=0), b""), r"Expected `int` >= 1 - at `\$.width`"),
    "zero height": (lambda d: payload(meta(height=0), b""), r"Expected `int` >= 1 - at `\$.height`"),
    "huge side": (lambda d: payload(meta(width=5000, height=1), b"\0" * 10000), r"<= 4096 - at `\$.width`"),
    "NaN token in intrinsics": (lambda d: payload(json.dumps(meta(fx=float("nan"))).encode(), BLOB),
                                "malformed metadata JSON"),
    "Inf in intrinsics": (lambda d: payload(json.dumps(meta()).replace('"cx": 159.5', '"cx": 1e999').encode(), BLOB),
                          "metadata section: Number out of range"),
    "negative focal length": (lambda d: payload(meta(fy=-1.0), BLOB), r"> 0.0 - at `\$.fy`"),
    "unknown field": (lambda d: payload(meta(gain=2), BLOB), "unknown field `gain`"),
    "missing field": (lambda d: payload({k: v for k, v in meta().items() if k != "cy"}, BLOB), "missing required field `cy`"),
    "wrong field type": (lambda d: payload(meta(width="four"), BLOB), r"Expected `int`, got `str` - at `\$.width`"),
    "blob in the metadata": (lambda d: payload(meta(data="AAAA"), BLOB), "must not hold the blob field 'data'"),
    "metadata not an object": (lambda d: payload([1, 2], BLOB), r"metadata section: Expected `object`, got `array`"),
    "Inf pixel": (lambda d: payload(meta(encoding="32FC1", width=2, height=1),
                                    np.array([1.0, np.inf], "<f4").tobytes()), r"1 pixel\(s\) are ±Inf \(first at pixel 1\)"),
    "negative pixel": (lambda d: payload(meta(encoding="32FC1", width=2, height=1),
                                         np.array([-0.5, 1.0], "<f4").tobytes()), r"1 pixel\(s\) are negative \(first at pixel 0\)"),
}


@pytest.mark.parametrize("case", REJECTED, ids=list(REJECTED))
def test_rejections_are_clear_decode_errors(case: str) -> None:
    mangle, reason = REJECTED[case]
    good = p.encode(p.DepthImage.from_array(H, mm_frame(6, 8), **K))
    with pytest.raises(p.DecodeError, match=reason) as err:
        p.decode(mangle(good), p.DepthImage, key="kagami/talos/sensor/depth")
    assert str(err.value).startswith("invalid DepthImage on kagami/talos/sensor/depth: ")


def test_wrong_message_type_and_size_limit() -> None:
    data = p.encode(example(p.DepthImage))
    with pytest.raises(p.DecodeError, match="a kagami binary payload; HeadPose travels as JSON"):
        p.decode(data, p.HeadPose)
    with pytest.raises(p.DecodeError, match="expected 'kagami.DepthImage/1'"):
        p.decode(data, p.DepthImage, encoding="application/x-kagami-binary;kagami.HeadPose/1")
    with pytest.raises(p.DecodeError, match="exceeds the 100-byte limit"):
        p.decode(data, p.DepthImage, max_bytes=100)
    with pytest.raises(p.DecodeError, match=f"exceeds the {binary.MAX_BINARY_PAYLOAD_BYTES}-byte limit"):
        p.decode(b"\0" * (binary.MAX_BINARY_PAYLOAD_BYTES + 1), p.DepthImage)
    big = p.DepthImage.from_array(H, np.zeros((4096, 4096), np.uint16), **K)  # 32 MiB of pixels
    with pytest.raises(p.EncodeError, match="exceeds the 16777216-byte binary payload limit"):
        p.encode(big)
    # a 640x480 float32 frame (1.2 MB, above the JSON limit) is fine
    assert p.decode(p.encode(p.DepthImage.from_array(H, m_frame(480, 640), **K)), p.DepthImage).width == 640


def test_constructor_and_array_helpers_validate() -> None:
    with pytest.raises(ValueError, match="needs 24"):
        p.DepthImage(header=H, width=4, height=3, encoding="16UC1", **K, data=b"\0" * 10)
    with pytest.raises(ValueError, match="finite"):
        p.DepthImage(header=H, width=4, height=3, encoding="16UC1", **{**K, "fx": float("nan")}, data=BLOB)
    with pytest.raises(ValueError, match="each side must be"):
        p.DepthImage(header=H, width=0, height=3, encoding="16UC1", **K, data=b"")
    with pytest.raises(ValueError, match="2-D"):
        p.DepthImage.from_array(H, np.zeros((2, 3, 4), np.uint16), **K)
    with pytest.raises(ValueError, match="uint16 millimetres"):
        p.DepthImage.from_array(H, np.zeros((2, 3), np.int32), **K)
    with pytest.raises(ValueError, match="±Inf"):
        p.DepthImage.from_array(H, np.full((2, 3), np.inf, np.float32), **K)
    strided = mm_frame()[::2, ::2]  # not contiguous: copied in row-major order
    np.testing.assert_array_equal(np.asarray(p.DepthImage.from_array(H, strided, **K).to_array()), strided)
    view = example(p.DepthImage).to_array()
    assert view.readonly and view.shape == (3, 4) and view.format == "H"


def test_echo_summary_never_prints_the_blob() -> None:
    img = p.DepthImage.from_array(H, m_frame(), **K)
    out = to_builtins(img)
    assert out["width"] == 320 and out["header"]["source"] == "camera"
    summary = out["data"]
    assert summary["bytes"] == 320 * 240 * 4 and summary["pixels"] == 320 * 240
    assert summary["no_return"] == int(np.isnan(m_frame()).sum())
    assert 0.5 <= summary["min_m"] <= summary["max_m"] <= 6.0
    assert len(json.dumps(out)) < 1000
    assert to_builtins(example(p.DepthImage))["data"] == {"bytes": 24, "pixels": 12, "no_return": 2,
                                                          "min_m": 1.2, "max_m": 2.52}


def test_float32_pixel_classes_match_numpy() -> None:
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**32, size=20_000, dtype=np.uint64).astype(np.uint32)
    specials = np.array([0x7F800000, 0xFF800000, 0x7FC00000, 0xFFC00000, 0x7F800001, 0x80000000, 0, 0x00000001,
                         0x7F7FFFFF, 0xFF7FFFFF, 0x807FFFFF], np.uint32)
    bits = np.concatenate([specials, bits, specials])
    values = bits.view(np.float32)
    nan, inf, negative = pixels._float32_flags(bits.astype("<u4").tobytes())

    def lanes(flags: int) -> np.ndarray:
        return np.array([(flags >> (32 * i + 31)) & 1 for i in range(len(bits))], bool)

    np.testing.assert_array_equal(lanes(nan), np.isnan(values))
    np.testing.assert_array_equal(lanes(inf), np.isinf(values))
    np.testing.assert_array_equal(lanes(negative), ~np.isnan(values) & (values < 0))


def test_schema_describes_the_metadata_and_names_the_blob() -> None:
    s = schema.json_schema(p.DepthImage)
    own = s["$defs"]["DepthImage"]
    assert s["$id"] == "kagami.DepthImage/1"
    assert "data" not in own["properties"] and "data" not in own["required"]
    assert own["x-kagami-blob"]["field"] == "data" and "x-kagami-binary" in own["x-kagami-blob"]["wire"]
    assert own["properties"]["encoding"]["enum"] == ["16UC1", "32FC1"]


class Chunk(p.Message, frozen=True, forbid_unknown_fields=True):
    """Any message with a blob gets the binary encoding (as issue 16's audio chunk will)."""

    BLOB = "samples"
    rate_hz: int
    samples: bytes


def test_any_message_with_a_blob_travels_binary() -> None:
    chunk = Chunk(header=H, rate_hz=16000, samples=b"\x01\x00\xff\x7f" * 100)
    assert p.encoding_string(Chunk) == "application/x-kagami-binary;kagami.Chunk/1"
    data = p.encode(chunk)
    assert data[:4] == b"KGMB" and data.endswith(chunk.samples)
    assert p.decode(data, Chunk, encoding=p.encoding_string(Chunk)) == chunk
    assert to_builtins(chunk)["samples"] == {"bytes": 400}
    with pytest.raises(p.EncodeError, match="only in the binary encoding"):
        p.encode_json(chunk)
    with pytest.raises(p.DecodeError, match="holds 'kagami.Chunk/1', expected 'kagami.DepthImage/1'"):
        p.decode(data, p.DepthImage)
