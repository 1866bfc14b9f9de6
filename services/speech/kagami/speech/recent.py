"""Duplicate detection for utterances: the same message delivered twice must not act twice
(a duplicated "again" would double a nudge)."""

from __future__ import annotations

from collections import OrderedDict


class RecentIds:
    """The last ``capacity`` message identities (header source, seq) seen."""

    def __init__(self, capacity: int = 256) -> None:
        self.capacity = capacity
        self._ids: OrderedDict[tuple[str, int], None] = OrderedDict()

    def seen_before(self, source: str, seq: int) -> bool:
        """True when (source, seq) was already seen; otherwise remembers it and returns False."""
        key = (source, seq)
        if key in self._ids:
            return True
        self._ids[key] = None
        if len(self._ids) > self.capacity:
            self._ids.popitem(last=False)
        return False
