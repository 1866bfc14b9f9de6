"""Target motions that drive the CCLIK step into its constraints (shared by the retarget tests)."""

from __future__ import annotations

import numpy as np

from kagami.retarget.cclik import CCLIK, Target


def swinging_crossing_targets(s: CCLIK, k: int, dt: float) -> dict[str, Target]:
    """Hand targets swinging through each other at 1.5 Hz (±0.25 m across, with their velocities):
    the arms are driven into each other fast, over and over."""
    p0 = s.positions(s.robot.q_reference)
    centre = 0.5 * (p0["left_wrist"] + p0["right_wrist"]) + np.array([0.3, 0.0, 0.2])
    w = 2 * np.pi * 1.5
    ph = w * k * dt
    off = np.array([0.05 * np.sin(2 * ph), 0.25 * np.cos(ph), 0.1 * np.sin(ph)])
    dv = w * np.array([0.1 * np.cos(2 * ph), -0.25 * np.sin(ph), 0.1 * np.cos(ph)])
    return {"left_wrist": Target(centre - off, -dv), "right_wrist": Target(centre + off, dv)}
