"""Which robot parts to highlight for the nearest self-collision pair (paper Sec. IV-B).

Retargeting reports the pair with the smallest distance d_j among its N_c checked pairs (the
distance that drives W_COL, Eqs. 11-16). The console highlights the two segments when d_j falls
below a warning distance. Pair members may be geometry names (``arm_left_4_link_0``) or link
names (``arm_left_4_link``); both select every visual part of that link.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

from kagami.protocol import RetargetStatus

WARN_DISTANCE_M = 0.05
_GEOM_SUFFIX = re.compile(r"_\d+$")


def link_of(name: str) -> str:
    """Link name of a geometry name (Pinocchio names geometry ``<link>_<index>``)."""
    return _GEOM_SUFFIX.sub("", name)


@dataclass(frozen=True)
class PairHighlight:
    pair: tuple[str, str]
    distance: float
    parts: tuple[int, ...]
    """Indices of the visual parts to highlight."""
    links: tuple[str, str]


def highlight(status: RetargetStatus | None, part_names: Sequence[str], part_links: Sequence[str],
              warn_distance: float = WARN_DISTANCE_M) -> PairHighlight | None:
    """The highlight for a RetargetStatus, or None when no pair is closer than ``warn_distance``."""
    if status is None or status.nearest_distance is None or len(status.nearest_pair) != 2:
        return None
    if status.nearest_distance >= warn_distance:
        return None
    a, b = status.nearest_pair
    wanted = {a, b, link_of(a), link_of(b)}
    parts = tuple(i for i, (n, link) in enumerate(zip(part_names, part_links)) if n in wanted or link in wanted)
    links = (a if a in part_links else link_of(a), b if b in part_links else link_of(b))
    return PairHighlight((a, b), float(status.nearest_distance), parts, links)
