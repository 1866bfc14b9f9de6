"""Convex collision geometry for the reduced model: every mesh becomes its convex hull or a fitted
capsule (never a raw mesh in the loop; paper Eqs. 9-10 need convex distances)."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin


def pin_to_coal(m: pin.SE3) -> coal.Transform3s:
    """A Pinocchio placement as a coal transform."""
    return coal.Transform3s(m.rotation, m.translation)


def to_hull(obj: pin.GeometryObject) -> None:
    """Replace a mesh by its convex hull (other shapes stay)."""
    geo = obj.geometry
    if isinstance(geo, coal.BVHModelBase):
        geo.buildConvexHull(True, "Qt")
        obj.geometry = geo.convex


def _vertices(geo: coal.CollisionGeometry) -> np.ndarray | None:
    if isinstance(geo, coal.BVHModelBase):
        return np.asarray(geo.vertices(), dtype=float).reshape(-1, 3)
    if isinstance(geo, coal.ConvexBase):
        return np.asarray(geo.points(), dtype=float).reshape(-1, 3)
    return None


def fit_capsule(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A capsule containing ``points`` (N x 3): centre, unit axis, radius, half length.

    Axis = principal direction of the points; radius = largest distance to the axis; half length
    chosen so the end caps contain the extreme points.
    """
    centre = 0.5 * (points.max(axis=0) + points.min(axis=0))
    _, _, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    axis = vt[0] / np.linalg.norm(vt[0])
    rel = points - centre
    t = rel @ axis
    perp = np.linalg.norm(rel - np.outer(t, axis), axis=1)
    radius = float(perp.max())
    # each point needs |t| <= half + sqrt(r^2 - perp^2)
    half = float(np.max(np.abs(t) - np.sqrt(np.maximum(radius**2 - perp**2, 0.0))))
    return centre, axis, radius, max(half, 0.0)


def to_capsule(obj: pin.GeometryObject) -> None:
    """Replace a mesh (or convex) by the capsule :func:`fit_capsule` fits to its scaled vertices."""
    pts = _vertices(obj.geometry)
    if pts is None or len(pts) < 4:
        return
    pts = pts * np.asarray(obj.meshScale, dtype=float)
    centre, axis, radius, half = fit_capsule(pts)
    z = np.array([0.0, 0.0, 1.0])
    rot = pin.Quaternion.FromTwoVectors(z, axis).matrix()
    obj.geometry = coal.Capsule(radius, 2.0 * half)
    obj.placement = obj.placement * pin.SE3(rot, centre)
    obj.meshScale = np.ones(3)
