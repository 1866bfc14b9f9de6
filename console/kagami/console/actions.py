"""The messages the console's buttons send (pure builders; the service stamps and publishes).

E-stop, resume, reset and stop go straight to the servo (``servo/command``), never through the
speech service, so the e-stop works when speech is down. Hands bypass retargeting (paper Sec. V).
"Push the arm" sends an ``ExternalWrench`` to the simulator so the servo's floating mode
(Sec. IX, Fig. 7) can be seen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kagami.protocol import ExternalWrench, HandCommand, Header, ServoCommand, SourceControl, Utterance

PUSH_DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "backward": (-1.0, 0.0, 0.0), "forward": (1.0, 0.0, 0.0), "up": (0.0, 0.0, 1.0),
    "down": (0.0, 0.0, -1.0), "outward": (0.0, 1.0, 0.0),
}
"""Push directions in the robot base frame; ``outward`` is mirrored for the right arm (-y)."""


def servo_command(header: Header, action: str, reason: str = "console") -> ServoCommand:
    return ServoCommand(header=header, action=action, reason=reason)  # type: ignore[arg-type]


def hand_command(header: Header, side: str, action: str) -> HandCommand:
    return HandCommand(header=header, side=side, action=action)  # type: ignore[arg-type]


def utterance(header: Header, text: str, operator: str = "console") -> Utterance:
    return Utterance(header=header, text=text, operator=operator)


def source_control(header: Header, action: str, source: str, item: str = "") -> SourceControl:
    if source == "bvh" and action == "start" and not item.strip():
        raise ValueError("choose a BVH clip to play (a file name the perception service can read)")
    return SourceControl(header=header, action=action, source=source, item=item.strip())  # type: ignore[arg-type]


@dataclass(frozen=True)
class PushSpec:
    """Which body to push, how hard and how long."""

    body: str
    direction: str
    force_n: float
    duration_s: float


def push_force(direction: str, force_n: float, right_side: bool) -> list[float]:
    if direction not in PUSH_DIRECTIONS:
        raise ValueError(f"unknown push direction {direction!r}; choose one of {', '.join(PUSH_DIRECTIONS)}")
    if not (0.0 < force_n <= 500.0):
        raise ValueError(f"push force must be in (0, 500] N, got {force_n}")
    d = np.array(PUSH_DIRECTIONS[direction])
    if direction == "outward" and right_side:
        d = -d
    return (force_n * d).tolist()


def push(header: Header, spec: PushSpec) -> ExternalWrench:
    right = "right" in spec.body
    return ExternalWrench(header=header, body=spec.body, force=push_force(spec.direction, spec.force_n, right),
                          duration_s=spec.duration_s)
