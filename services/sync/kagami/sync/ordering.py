"""Ordering of one stream's messages: new, duplicate, out-of-order or a restarted publisher.

Judged from the header alone (source id, sequence number, source monotonic stamp) against the
last accepted message of the stream:

====================  ============================  ===================  ============
seq vs last           stamp vs last                 same source          verdict
====================  ============================  ===================  ============
(no last message)     -                             -                    first
any                   any                           no                   restart
equal                 equal                         yes                  duplicate
equal or lower        newer                         yes                  restart
equal or lower        equal or older                yes (not duplicate)  out_of_order
higher                newer                         yes                  new
higher                equal or older                yes                  out_of_order
====================  ============================  ===================  ============

A lower sequence number with a newer stamp is a publisher that restarted (its counter began
again at 0 while its clock went on). Duplicates and out-of-order messages are dropped and counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Verdict = Literal["first", "new", "duplicate", "out_of_order", "restart"]
ACCEPTED: frozenset[str] = frozenset({"first", "new", "restart"})


@dataclass(frozen=True)
class LastSeen:
    """Identity of the last accepted message of a stream."""

    source: str
    seq: int
    stamp_ns: int


def classify(last: LastSeen | None, source: str, seq: int, stamp_ns: int) -> Verdict:
    """Verdict for a message (source, seq, stamp) given the last accepted one (see the table)."""
    if last is None:
        return "first"
    if source != last.source:
        return "restart"
    if seq == last.seq and stamp_ns == last.stamp_ns:
        return "duplicate"
    if seq <= last.seq:
        return "restart" if stamp_ns > last.stamp_ns else "out_of_order"
    return "new" if stamp_ns > last.stamp_ns else "out_of_order"
