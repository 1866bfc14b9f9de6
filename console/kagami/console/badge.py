"""The mode badge and contact indicator, from the servo's ServoStatus (paper Secs. VII, IX).

The servo is in one of four modes: ``tracking`` (computed-torque tracking, Eq. 22), ``floating``
(gravity compensation only, after the disturbance observer saw contact), ``halted`` (holding
posture) or ``estop`` (latched). What the badge shows is what the servo last *reported*: an
e-stop the console sent but the servo has not confirmed is shown as unconfirmed, and a silent
servo is shown as unknown, never as the last good mode.
"""

from __future__ import annotations

from dataclasses import dataclass

from kagami.protocol import ServoStatus

SERVO_STALE_S = 1.0
"""ServoStatus comes at 10 Hz: older than this, the mode is unknown."""

COLORS = {"tracking": "#2f9e44", "floating": "#1971c2", "halted": "#f08c00", "estop": "#e03131",
          "unknown": "#868e96"}
LABELS = {"tracking": "TRACKING", "floating": "FLOATING", "halted": "HALTED", "estop": "E-STOP LATCHED",
          "unknown": "NO SERVO"}
HELP = {
    "tracking": "following the operator",
    "floating": "contact detected: gravity compensation only, push it freely",
    "halted": "holding posture; say or press Resume to track again",
    "estop": "emergency stop latched; press Reset, then Resume",
    "unknown": "no servo status",
}


@dataclass(frozen=True)
class Badge:
    mode: str
    label: str
    color: str
    detail: str
    contact: bool | None
    """None when unknown."""
    estop_unconfirmed: bool


def badge(status: ServoStatus | None, received_at: float | None, now: float, *,
          servo_alive: bool = True, estop_sent_at: float | None = None,
          stale_s: float = SERVO_STALE_S) -> Badge:
    """The badge for the newest ServoStatus received at ``received_at`` (console clock).

    ``estop_sent_at``: when the console sent an e-stop the servo has not yet reported (the caller
    clears it once a ServoStatus with mode ``estop`` arrives, or on reset)."""
    if status is None or received_at is None or not servo_alive or now - received_at > stale_s:
        if not servo_alive:
            detail = "servo not running"
        elif status is None or received_at is None:
            detail = "no servo status received yet"
        else:
            detail = f"servo silent for {now - received_at:.1f} s"
        mode, contact = "unknown", None
    else:
        mode, contact = status.mode, status.contact
        detail = HELP[mode] + (f" ({status.reason})" if status.reason else "")
    unconfirmed = estop_sent_at is not None and mode != "estop"
    if unconfirmed:
        detail = "E-STOP SENT, not yet confirmed by the servo; " + detail
    return Badge(mode=mode, label=LABELS[mode], color=COLORS[mode], detail=detail, contact=contact,
                 estop_unconfirmed=unconfirmed)
