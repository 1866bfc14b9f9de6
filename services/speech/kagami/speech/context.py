"""The context of the context-sensitive grammar (paper Section V): what "again", "more" and "it"
refer to.

Only a nudge sets the context. Stop, emergency stop and reset forget it, so after a stop "again"
is rejected rather than moving the robot; hand commands, resume and rejections leave it alone.
"""

from __future__ import annotations

from dataclasses import dataclass

from kagami.protocol import EStopSpec, NudgeSpec, ResetSpec, StopSpec
from kagami.protocol.messages import CommandSpec


@dataclass(frozen=True)
class Context:
    """The last accepted nudge (repeated by "again"/"more"; its hand is "it")."""

    last_nudge: NudgeSpec | None = None

    @property
    def last_descriptor(self) -> str | None:
        return self.last_nudge.descriptor if self.last_nudge is not None else None

    def after(self, spec: CommandSpec) -> Context:
        """The context once ``spec`` has been accepted."""
        if isinstance(spec, NudgeSpec):
            return Context(last_nudge=spec)
        if isinstance(spec, (StopSpec, EStopSpec, ResetSpec)):
            return Context()
        return self
