"""The self-collision pair rule (paper Eqs. 9-16): which pairs of link geometry are checked.

One rule for both models of a profile, Pinocchio's reduced model (:mod:`kagami.robot.model`, used by
retargeting, servo and console) and the sim's MuJoCo model (``kagami.sim.model``): every pair of
geometry-carrying links, minus, counted by reason in this order,

- ``same_body``: both move with one rigid body (the same joint moves them);
- ``adjacent``: their bodies are joined by one joint (parent and child), whose geometry touches by
  design;
- ``link_filter``: a link outside the profile's ``collision.links`` globs;
- ``srdf``: a link pair the SRDF disables (with ``collision.use_srdf``);
- ``profile``: a pair matching one of the profile's ``collision.disabled_pairs`` glob pairs, in
  either order.

Each model then drops the pairs already within the safety margin at the reference posture with
its own distance computation (Pinocchio's coal hulls, MuJoCo's hulls). Pure: no Pinocchio, no MuJoCo.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from dataclasses import dataclass

from .profile import RobotProfile
from .srdf import srdf_disabled_pairs

REASONS = ("same_body", "adjacent", "srdf", "profile", "link_filter")
"""Why a candidate pair is dropped (the keys of :func:`select_pairs`' counts)."""


@dataclass(frozen=True)
class Link:
    """A geometry-carrying link as the rule sees it."""

    name: str
    body: int
    """The rigid body moving it: the id of the joint that moves it (0: the fixed base)."""
    parent: int
    """The rigid body that body hangs from (its parent joint's id; the base's is the base)."""


def _glob_pair(a: str, b: str, patterns: Sequence[tuple[str, str]]) -> bool:
    return any((fnmatch.fnmatchcase(a, p) and fnmatch.fnmatchcase(b, q)) or
               (fnmatch.fnmatchcase(b, p) and fnmatch.fnmatchcase(a, q)) for p, q in patterns)


@dataclass(frozen=True)
class PairRule:
    """The profile's pair filter: link globs, SRDF-disabled pairs, the profile's disabled glob pairs."""

    links: tuple[str, ...] = ()
    srdf: frozenset[frozenset[str]] = frozenset()
    disabled: tuple[tuple[str, str], ...] = ()

    @staticmethod
    def of(profile: RobotProfile) -> PairRule:
        col = profile.collision
        srdf = srdf_disabled_pairs(profile.srdf_path) if col.use_srdf else set()
        return PairRule(col.links, frozenset(srdf), col.disabled_pairs)

    def allows(self, link: str) -> bool:
        return not self.links or any(fnmatch.fnmatchcase(link, p) for p in self.links)

    def drop_reason(self, a: Link, b: Link) -> str | None:
        """Why the pair (a, b) is not checked (one of :data:`REASONS`), or None when it is."""
        if a.body == b.body:
            return "same_body"
        if a.parent == b.body or b.parent == a.body:
            return "adjacent"
        if not (self.allows(a.name) and self.allows(b.name)):
            return "link_filter"
        if frozenset((a.name, b.name)) in self.srdf:
            return "srdf"
        if _glob_pair(a.name, b.name, self.disabled):
            return "profile"
        return None


def select_pairs(links: Sequence[Link], rule: PairRule) -> tuple[list[tuple[int, int]], dict[str, int]]:
    """Index pairs (i < j into ``links``, in order) the rule keeps, and how many it dropped per reason."""
    dropped = dict.fromkeys(REASONS, 0)
    kept = []
    for i, a in enumerate(links):
        for j in range(i + 1, len(links)):
            reason = rule.drop_reason(a, links[j])
            if reason is None:
                kept.append((i, j))
            else:
                dropped[reason] += 1
    return kept, dropped
