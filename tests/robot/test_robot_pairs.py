"""The one self-collision pair rule (kagami.robot.pairs): each reason on its own, and the pairs the
reduced Pinocchio models keep with it (the sim's MuJoCo pairs are checked equal to these in
tests/sim/test_sim_model.py)."""

from __future__ import annotations

import pytest

from kagami.robot import Link, PairRule, build_model, load_profile, select_pairs

BASE, TORSO, ARM_L, HAND_L, ARM_R = 0, 1, 2, 3, 4
"""A toy tree: base -> torso -> (left arm -> left hand, right arm)."""
PARENT = {BASE: BASE, TORSO: BASE, ARM_L: TORSO, HAND_L: ARM_L, ARM_R: TORSO}


def _link(name: str, body: int) -> Link:
    return Link(name, body, PARENT[body])


def test_each_reason_drops_its_pairs():
    rule = PairRule(srdf=frozenset({frozenset(("arm_r", "hand_l"))}), disabled=(("torso*", "arm_l"),))
    torso, torso_cover = _link("torso", TORSO), _link("torso_cover", TORSO)
    arm_l, hand_l, arm_r = _link("arm_l", ARM_L), _link("hand_l", HAND_L), _link("arm_r", ARM_R)
    base = _link("base", BASE)
    assert rule.drop_reason(torso, torso_cover) == "same_body"
    assert rule.drop_reason(arm_l, torso) == rule.drop_reason(hand_l, arm_l) == "adjacent"
    assert rule.drop_reason(base, torso) == "adjacent"  # the fixed base and the first joint's body
    assert rule.drop_reason(hand_l, arm_r) == rule.drop_reason(arm_r, hand_l) == "srdf"
    assert rule.drop_reason(base, arm_l) is None
    assert rule.drop_reason(hand_l, torso) is None and rule.drop_reason(base, hand_l) is None
    assert PairRule(disabled=(("hand_*", "base"),)).drop_reason(base, hand_l) == "profile"  # either order
    assert PairRule(links=("hand_*", "base")).drop_reason(base, arm_r) == "link_filter"
    assert PairRule(links=("hand_*", "base")).drop_reason(base, hand_l) is None


def test_select_pairs_keeps_order_and_counts_reasons():
    links = [_link("base", BASE), _link("torso", TORSO), _link("arm_l", ARM_L), _link("hand_l", HAND_L),
             _link("arm_r", ARM_R)]
    kept, dropped = select_pairs(links, PairRule(srdf=frozenset({frozenset(("arm_r", "hand_l"))})))
    assert kept == [(0, 2), (0, 3), (0, 4), (1, 3), (2, 4)]
    assert dropped == {"same_body": 0, "adjacent": 4, "srdf": 1, "profile": 0, "link_filter": 0}
    assert len(kept) + sum(dropped.values()) == len(links) * (len(links) - 1) // 2


@pytest.mark.parametrize("robot,kept,dropped", [
    ("talos", 833, {"same_body": 169, "adjacent": 69, "srdf": 255, "profile": 0, "link_filter": 0,
                    "touching_at_reference": 0}),
    ("icub", 263, {"same_body": 84, "adjacent": 25, "srdf": 0, "profile": 0, "link_filter": 0,
                   "touching_at_reference": 6}),
])
def test_reduced_model_pairs(robot, kept, dropped):
    """The pairs the reduced models kept before the rule moved here (the README's 833 for Talos)."""
    rm = build_model(load_profile(robot))
    assert len(rm.pairs) == kept and rm.dropped_pairs == dropped
    assert len(rm.collision_model.collisionPairs) == kept
