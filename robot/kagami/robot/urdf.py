"""What the profile loader reads from a URDF: joint limits and mimic joints (XML only, no Pinocchio)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from .profile import MimicJoint


def urdf_joint_limits(urdf: Path) -> dict[str, dict[str, float]]:
    """Per-joint ``lower``/``upper``/``velocity``/``effort`` from the URDF's <limit> elements."""
    out: dict[str, dict[str, float]] = {}
    for joint in ET.parse(urdf).getroot().iter("joint"):
        limit = joint.find("limit")
        if limit is None:
            continue
        out[joint.get("name", "")] = {k: float(v) for k, v in limit.attrib.items()
                                      if k in ("lower", "upper", "velocity", "effort")}
    return out


def _optional_float(element: ET.Element | None, key: str) -> float | None:
    value = element.get(key) if element is not None else None
    return float(value) if value is not None else None


def _mimic_joint(joint: ET.Element, mimic: ET.Element, child: ET.Element) -> MimicJoint:
    ax = joint.find("axis")
    axis = tuple(float(v) for v in (ax.get("xyz", "1 0 0") if ax is not None else "1 0 0").split())
    lim = joint.find("limit")
    return MimicJoint(name=joint.get("name", ""), child=child.get("link", ""), driver=mimic.get("joint", ""),
                      multiplier=float(mimic.get("multiplier", "1")), offset=float(mimic.get("offset", "0")),
                      axis=axis, lower=_optional_float(lim, "lower"), upper=_optional_float(lim, "upper"))


def urdf_mimic_joints(urdf: Path) -> tuple[MimicJoint, ...]:
    """Every URDF joint carrying a ``<mimic>`` tag (fixed or not), in file order."""
    out = []
    for joint in ET.parse(urdf).getroot().findall("joint"):
        mimic, child = joint.find("mimic"), joint.find("child")
        if mimic is not None and child is not None:
            out.append(_mimic_joint(joint, mimic, child))
    return tuple(out)
