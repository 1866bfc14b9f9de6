"""What Kagami reads from an SRDF: the link pairs it disables for self-collision."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path


def srdf_disabled_pairs(srdf: Path | str | None) -> set[frozenset[str]]:
    """``<disable_collisions link1 link2>`` link pairs of an SRDF file (empty without one)."""
    if srdf is None:
        return set()
    return {frozenset((el.get("link1", ""), el.get("link2", "")))
            for el in ET.parse(srdf).getroot().iter("disable_collisions")}
