"""Where an accepted command goes besides ``speech/command`` (paper Section V).

Hand open/close goes straight to the servo's hand interface (bypassing retargeting), stop /
resume / emergency stop / reset go to the servo as mode requests; nudges travel on
``speech/command`` only, where sync accumulates them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from kagami.protocol import EStopSpec, HandCommandSpec, ResetSpec, ResumeSpec, StopSpec
from kagami.protocol.messages import CommandSpec

ServoAction = Literal["stop", "resume", "estop", "reset"]

_SERVO: dict[type, ServoAction] = {StopSpec: "stop", ResumeSpec: "resume", EStopSpec: "estop", ResetSpec: "reset"}


@dataclass(frozen=True)
class Route:
    """Extra outputs of one command: a hand request, a servo mode request, or neither."""

    hand: HandCommandSpec | None = None
    servo: ServoAction | None = None


def route(spec: CommandSpec) -> Route:
    """The extra outputs of ``spec`` (nudges and rejections have none)."""
    if isinstance(spec, HandCommandSpec):
        return Route(hand=spec)
    action = _SERVO.get(type(spec))
    return Route(servo=action) if action is not None else Route()
