"""The servo's mode state machine: tracking | floating | halted | estop (paper Section VII + safety).

* tracking — computed torque tracks the reference (Eqs. 20-22).
* floating — gravity compensation only (the paper's *floating mode*), entered when the disturbance
  observer raises contact; a person can push the arm away. Left only on an explicit resume.
* halted   — hold the posture at halt time with zero velocity. Entered on a stop command, a stale
  reference (older than the timeout, as MoveIt Servo does), a stale robot state or a non-finite
  value. Left on resume once fresh references arrive (or automatically at start-up when
  ``auto_start``: the first fresh reference after the service starts).
* estop    — latched: only an explicit reset leaves it, into ``halted`` (then resume is needed).

Resume is refused while the contact is still present (residual above the release threshold: the
hysteresis) or without fresh references; the refusal is reported as the reason. :func:`step` is a
pure function of the current state, this tick's inputs and at most one operator command.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

Mode = Literal["tracking", "floating", "halted", "estop"]
Command = Literal["stop", "resume", "estop", "reset"]

STARTUP_REASON = "waiting for fresh references"


@dataclass(frozen=True)
class ModeState:
    mode: Mode = "halted"
    reason: str = STARTUP_REASON
    since_ns: int = 0
    auto_start: bool = True
    """Still allowed to enter tracking without a resume (only until the first tracking)."""


@dataclass(frozen=True)
class ModeInputs:
    """What the servo knows this tick."""

    ref_fresh: bool
    contact: bool
    contact_clear: bool
    state_fresh: bool = True
    fault: str | None = None


def _to(state: ModeState, mode: Mode, reason: str, now_ns: int) -> ModeState:
    if mode == state.mode:
        return replace(state, reason=reason)
    return replace(state, mode=mode, reason=reason, since_ns=now_ns,
                   auto_start=state.auto_start and mode != "tracking")


def _resume(state: ModeState, inp: ModeInputs, now_ns: int, why: str) -> ModeState:
    if not inp.ref_fresh:
        return replace(state, reason="resume refused: no fresh reference")
    if not inp.contact_clear:
        return replace(state, reason="resume refused: contact still present")
    return _to(state, "tracking", why, now_ns)


def step(state: ModeState, inp: ModeInputs, command: Command | None, now_ns: int) -> ModeState:
    """Next mode state (priority: e-stop latch, faults, stop, then mode-specific rules)."""
    if command == "estop":
        return _to(state, "estop", "e-stop", now_ns)
    if state.mode == "estop":
        if command == "reset":
            return _to(state, "halted", "e-stop reset: waiting for resume", now_ns)
        return state
    if inp.fault is not None:
        return _to(state, "halted", inp.fault, now_ns) if state.reason != inp.fault or state.mode != "halted" else state
    if not inp.state_fresh:
        return state if state.mode == "halted" and state.reason == "robot state stale" else \
            _to(state, "halted", "robot state stale", now_ns)
    if command == "stop":
        return _to(state, "halted", "stop command", now_ns)
    if state.mode == "tracking":
        if not inp.ref_fresh:
            return _to(state, "halted", "reference stale", now_ns)
        if inp.contact:
            return _to(state, "floating", "contact detected", now_ns)
        return state
    if state.mode == "floating":
        if command == "resume":
            return _resume(state, inp, now_ns, "resumed from floating")
        return state
    # halted
    if command == "resume":
        return _resume(state, inp, now_ns, "resumed")
    if state.auto_start and inp.ref_fresh and inp.contact_clear:
        return _to(state, "tracking", "started on fresh references", now_ns)
    return state
