"""Triangle meshes of the robot's visual geometry (URDF meshes via trimesh, or primitives)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import trimesh

DEFAULT_RGB = (200, 200, 200)


@dataclass(frozen=True)
class PartMesh:
    """One visual geometry: vertices in its own frame (mesh scale applied), faces, colour."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgb: tuple[int, int, int]


def _primitive(geometry: object) -> trimesh.Trimesh | None:
    kind = type(geometry).__name__
    if kind == "Box":
        return trimesh.creation.box(extents=2.0 * np.asarray(geometry.halfSide))  # type: ignore[attr-defined]
    if kind == "Sphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=geometry.radius)  # type: ignore[attr-defined]
    if kind == "Cylinder":
        return trimesh.creation.cylinder(radius=geometry.radius, height=2.0 * geometry.halfLength)  # type: ignore[attr-defined]
    if kind == "Capsule":
        return trimesh.creation.capsule(radius=geometry.radius, height=2.0 * geometry.halfLength)  # type: ignore[attr-defined]
    return None


def _rgb(color: np.ndarray) -> tuple[int, int, int]:
    c = np.clip(np.asarray(color, float)[:3], 0.0, 1.0)
    if not np.any(c):
        return DEFAULT_RGB
    return tuple(int(round(255 * v)) for v in c)  # type: ignore[return-value]


def part_mesh(obj: pin.GeometryObject) -> PartMesh:
    """Mesh of one geometry object; raises ValueError when it cannot be loaded."""
    mesh = None
    path = Path(obj.meshPath) if obj.meshPath else None
    if path is not None and path.is_file():
        loaded = trimesh.load(str(path), force="mesh")
        if isinstance(loaded, trimesh.Trimesh):
            mesh = loaded
    if mesh is None:
        mesh = _primitive(obj.geometry)
    if mesh is None:
        raise ValueError(f"cannot load visual geometry {obj.name!r} ({obj.meshPath or type(obj.geometry).__name__})")
    vertices = np.asarray(mesh.vertices, float) * np.asarray(obj.meshScale, float)
    faces = np.asarray(mesh.faces, np.uint32)
    if np.prod(np.sign(obj.meshScale)) < 0:
        faces = faces[:, ::-1].copy()  # mirrored mesh: keep outward normals
    return PartMesh(obj.name, vertices.astype(np.float32), faces, _rgb(obj.meshColor))


def load_parts(visual: pin.GeometryModel) -> tuple[list[PartMesh], list[str]]:
    """Every loadable visual mesh, and a message for each one that failed."""
    parts, errors = [], []
    for obj in visual.geometryObjects:
        try:
            parts.append(part_mesh(obj))
        except ValueError as exc:
            errors.append(str(exc))
    return parts, errors
