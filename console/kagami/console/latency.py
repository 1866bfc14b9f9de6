"""End-to-end latency from message headers.

Every header carries ``origin``, the trace of the newest sensor input it derives from (keypoints
-> task frame -> joint reference -> joint command -> joint state), so latency is the receive time
minus the origin's stamp. Monotonic stamps compare only on one host; when the origin's monotonic
stamp is ahead of the local clock (another host), the wall clocks are used instead.
"""

from __future__ import annotations

from kagami.protocol import Header


MAX_PLAUSIBLE_NS = 3_600_000_000_000
"""A monotonic difference outside [0, 1 h) means the origin's clock is another host's."""


def origin_latency_ms(header: Header, now_mono_ns: int, now_wall_ns: int) -> float | None:
    """Milliseconds from the header's origin to now; None when the header has no origin."""
    origin = header.origin
    if origin is None:
        return None
    mono = now_mono_ns - origin.stamp_ns
    if 0 <= mono < MAX_PLAUSIBLE_NS:
        return mono / 1e6
    return max(now_wall_ns - origin.wall_ns, 0) / 1e6
