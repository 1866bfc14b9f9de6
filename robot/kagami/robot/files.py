"""Where a robot's files are: the shipped profiles and unit parameters (package data) and the
URDF/SRDF models of the installed ``example-robot-data``."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

from .profile import ProfileError

PROFILE_DIR = Path(__file__).resolve().parent / "profiles"
"""Shipped robot profiles: ``profiles/<name>.toml``."""
PARAMS_DIR = Path(__file__).resolve().parent / "params"
"""Identified position-control-unit parameters: ``params/<profile>.json`` (``kagami servo identify``)."""


def robots_share() -> Path:
    """The ``share`` folder of the installed example-robot-data (holds ``example-robot-data/``)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ProfileError("the example-robot-data package is not installed") from None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise ProfileError(f"example-robot-data is installed but has no robots folder under {share}")
    return share


def list_profiles() -> list[str]:
    """Names of the shipped profiles."""
    return sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))


def default_params_path(profile: str) -> Path:
    """The unit parameters of a profile (a shipped name or a profile path: its file stem)."""
    return PARAMS_DIR / f"{Path(profile).stem}.json"


def profile_file(name_or_path: str) -> Path:
    """A shipped profile by robot name, or any profile file by path (ProfileError when missing)."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or "/" in name_or_path or "\\" in name_or_path:
        if not candidate.is_file():
            raise ProfileError(f"robot profile file {name_or_path!r} does not exist")
        return candidate.resolve()
    path = PROFILE_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise ProfileError(f"unknown robot {name_or_path!r}; known robots: {', '.join(list_profiles())} "
                           f"(or pass a path to a profile .toml)")
    return path


def model_file(rel: str, share: Path, what: str, source: Path) -> Path:
    """A model file named relative to example-robot-data's robots folder (or absolute)."""
    p = Path(rel)
    if not p.is_absolute():
        p = share / "example-robot-data" / "robots" / rel
    if not p.is_file():
        raise ProfileError(f"{source.name}: {what} {rel!r} not found (looked for {p})")
    return p
