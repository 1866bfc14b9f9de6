"""Kagami robot: what a robot is to Kagami (see ``robot/README.md``).

A robot is a profile (:mod:`.profile`, read by :mod:`.loader` from ``profiles/<name>.toml``); its
URDF/SRDF readers (:mod:`.urdf`, :mod:`.srdf`); the reduced Pinocchio model with convex collision
geometry (:mod:`.model`, :mod:`.geometry`); the one self-collision pair rule (:mod:`.pairs`); the
poser that draws it (:mod:`.poser`); the descriptor maps of Eqs. 1-4 (:mod:`.scaling`); and the
identified unit parameters (``params/<name>.json``, :func:`default_params_path`).

The Pinocchio-based names (``build_model``, ``RobotModel``, ``CollisionPair``, ``RobotPoser``) are
imported on first use, so reading a profile (the sim does) does not load Pinocchio.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .files import PARAMS_DIR, PROFILE_DIR, default_params_path, list_profiles, robots_share
from .loader import load_profile, parse_profile
from .pairs import Link, PairRule, select_pairs
from .profile import (ActuatorParams, CollisionSettings, Descriptor, Gains, Hand, HeadJoints, MimicJoint, ProfileError,
                      RobotProfile, Scaling, ScalingGroup)
from .scaling import DescriptorMap, StackedMaps, build_maps, human_lengths
from .srdf import srdf_disabled_pairs
from .urdf import urdf_joint_limits, urdf_mimic_joints

if TYPE_CHECKING:
    from .model import CollisionPair, RobotModel, build_model
    from .poser import RobotPoser

_LAZY = {"build_model": "model", "RobotModel": "model", "CollisionPair": "model", "RobotPoser": "poser"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "PARAMS_DIR", "PROFILE_DIR", "default_params_path", "list_profiles", "robots_share", "load_profile",
    "parse_profile", "Link", "PairRule", "select_pairs", "ActuatorParams", "CollisionSettings", "Descriptor",
    "Gains", "Hand", "HeadJoints", "MimicJoint", "ProfileError", "RobotProfile", "Scaling", "ScalingGroup",
    "DescriptorMap", "StackedMaps", "build_maps", "human_lengths", "srdf_disabled_pairs", "urdf_joint_limits",
    "urdf_mimic_joints", "build_model", "RobotModel", "CollisionPair", "RobotPoser",
]
