"""Expected message rates (from the protocol's TOPICS table) and how a measured rate compares.

The paper's architecture runs its streams at fixed rates (Sec. II: keypoints ~14 Hz, head ~20 Hz,
servo 200 Hz); the console shows every service's measured rates against those, so an operator
sees at once a stream that is silent, slow or flooding.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from kagami.protocol import TOPICS, Topic

RateStatus = Literal["ok", "low", "high", "silent", "on-demand"]

_HZ = re.compile(r"(\d+(?:\.\d+)?)\s*Hz")

LOW_FRACTION = 0.7
"""A periodic stream below this fraction of its expected rate is ``low``."""
HIGH_FACTOR = 1.5
"""A periodic stream above this multiple of its expected rate is ``high``."""
SILENT_HZ = 0.05
"""Below this a periodic stream counts as ``silent``."""


def expected_hz(rate_text: str) -> float | None:
    """The nominal rate of a TOPICS ``rate`` text ("~14 Hz", "200 Hz (one per frame)"); None when
    the stream is event driven ("on demand", "per utterance")."""
    match = _HZ.search(rate_text)
    return float(match.group(1)) if match else None


def topic_for_suffix(suffix: str) -> Topic | None:
    """The TOPICS entry of a key suffix (``health/<id>`` maps to ``health/*``), or None."""
    lookup = "health/*" if suffix.startswith("health/") else suffix
    for topic in TOPICS:
        if topic.suffix == lookup:
            return topic
    return None


def expected_for(suffix: str) -> float | None:
    topic = topic_for_suffix(suffix)
    return expected_hz(topic.rate) if topic is not None else None


@dataclass(frozen=True)
class RateCheck:
    """One measured stream rate against its expected rate."""

    suffix: str
    measured_hz: float
    expected_hz: float | None
    status: RateStatus


def classify(measured_hz: float, expected: float | None) -> RateStatus:
    """ok / low / high / silent for a periodic stream; on-demand when no rate is expected."""
    if expected is None:
        return "on-demand"
    if measured_hz < SILENT_HZ:
        return "silent"
    if measured_hz < LOW_FRACTION * expected:
        return "low"
    if measured_hz > HIGH_FACTOR * expected:
        return "high"
    return "ok"


def check(suffix: str, measured_hz: float) -> RateCheck:
    expected = expected_for(suffix)
    return RateCheck(suffix, measured_hz, expected, classify(measured_hz, expected))
