"""Pixel encodings of depth images: size and type of a pixel, what "no return" is, and the value
check of float32 pixels, all without numpy (the protocol depends on msgspec only).

- ``16UC1``: uint16 millimetres. ``0`` means no return; every other value is a valid range.
- ``32FC1``: float32 metres. NaN (any NaN bit pattern, either sign) means no return, and so does
  ``0.0``, as many drivers write it; ±Inf and negative values are rejected.

Pixels are little-endian, row-major (top row first, left to right), with no row padding.
"""

from __future__ import annotations

import functools
import sys
from typing import Literal

DepthEncoding = Literal["16UC1", "32FC1"]
"""Pixel encodings of :class:`kagami.protocol.messages.DepthImage` (the names of ROS ``sensor_msgs``)."""

BYTES_PER_PIXEL: dict[str, int] = {"16UC1": 2, "32FC1": 4}
FORMAT: dict[str, str] = {"16UC1": "H", "32FC1": "f"}
"""Python buffer format code of one pixel (``memoryview.cast``, ``array``, numpy's ``np.asarray``)."""
ENCODING_OF_FORMAT: dict[str, str] = {"H": "16UC1", "f": "32FC1"}
MM_PER_M = 1000.0


def require_little_endian_host() -> None:
    """The array helpers hand out the wire bytes as native pixels: only right on little-endian hosts."""
    if sys.byteorder != "little":  # pragma: no cover - every supported host is little-endian
        raise RuntimeError("depth image array helpers need a little-endian host (the wire is little-endian)")


@functools.lru_cache(maxsize=2)
def _lanes(n: int) -> tuple[int, int, int, int]:
    """Masks repeating one 32-bit word ``n`` times: 0x7FFFFFFF, 0x80000000, 0x007FFFFF, 0x00800000."""
    def rep(word: int) -> int:
        return int.from_bytes(word.to_bytes(4, "little") * n, "little")

    return rep(0x7FFFFFFF), rep(0x80000000), rep(0x007FFFFF), rep(0x00800000)


def _float32_flags(data: bytes) -> tuple[int, int, int]:
    """Bit 31 of lane i (bit 32 i + 31) of each result flags float32 number i of ``data`` as NaN,
    as ±Inf, or as negative (sign set, not NaN, not -0.0).

    The buffer is read as one big integer whose 32-bit lanes are the floats' bits; with ``a`` a
    lane's magnitude bits (sign cleared), NaN is ``a > 0x7F800000``, Inf or NaN ``a >= 0x7F800000``
    and non-zero ``a >= 1``, each tested by an addition that sets bit 31 exactly then and never
    carries out of the lane. So every pixel is tested at C speed, without numpy.
    """
    magnitude, sign, below_nan, below_inf = _lanes(len(data) // 4)
    x = int.from_bytes(data, "little")
    a = x & magnitude
    nan = (a + below_nan) & sign
    inf = ((a + below_inf) & sign) ^ nan
    negative = x & ((a + magnitude) & sign)
    negative ^= negative & nan
    return nan, inf, negative


def _first(flags: int) -> int:
    """Index of the lowest flagged lane."""
    return ((flags & -flags).bit_length() - 1) // 32


_BELOW_0X7F = bytes(range(0x7F))


def float32_depth_problem(data: bytes) -> str | None:
    """None when every float32 pixel of ``data`` is NaN or finite and >= 0; else what is wrong."""
    if not data[3::4].translate(None, _BELOW_0X7F):
        return None  # every top byte < 0x7F: positive (sign clear) and finite (exponent < 0xFF)
    _, inf, negative = _float32_flags(data)
    for flags, what in ((inf, "±Inf"), (negative, "negative")):
        if flags:
            return (f"{flags.bit_count()} pixel(s) are {what} (first at pixel {_first(flags)}); 32FC1 pixels "
                    "are metres >= 0, or NaN for no return")
    return None


def no_return_count(encoding: str, data: bytes) -> int:
    """How many pixels hold no return (0 in 16UC1; NaN or 0.0 in 32FC1)."""
    if encoding == "16UC1":
        return memoryview(data).cast("H").tolist().count(0)
    nan, _, _ = _float32_flags(data)
    zeros = memoryview(data).cast("f").tolist().count(0.0)
    return nan.bit_count() + zeros


def range_m(encoding: str, data: bytes) -> tuple[float, float] | None:
    """(nearest, farthest) valid depth in metres, or None when no pixel holds a return."""
    values = memoryview(data).cast(FORMAT[encoding]).tolist()
    valid = [v for v in values if v == v and v > 0]  # NaN != NaN; 0 is no return in both encodings
    if not valid:
        return None
    scale = 1.0 / MM_PER_M if encoding == "16UC1" else 1.0
    return min(valid) * scale, max(valid) * scale
