"""The servo's mode changes read from its log (``mode X: reason`` lines): when a test or benchmark
cut off from the bus (a dead router) still needs to know when the servo reacted."""

from __future__ import annotations

import re
from datetime import datetime

MODE_LINE = re.compile(r'ts=(\S+)Z .*msg="?mode (\w+): ([^"]*)')


def mode_changes(log: str) -> list[tuple[float, str, str]]:
    """(wall time s, mode, reason) of each mode change in a servo's text log, in order."""
    out = []
    for line in log.splitlines():
        m = MODE_LINE.search(line)
        if m:
            out.append((datetime.fromisoformat(m.group(1) + "+00:00").timestamp(), m.group(2), m.group(3)))
    return out
