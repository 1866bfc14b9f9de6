"""Fixtures of the fault tests: the robot model and a 200 Hz reference stream played by the test."""

from __future__ import annotations

from support.references import references, talos

__all__ = ["references", "talos"]
