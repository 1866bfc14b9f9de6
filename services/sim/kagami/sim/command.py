"""Joint and hand commands to the simulated position control units: validation, clamping, and the
hold-on-timeout watchdog (safety beats tracking: a dead command stream makes the robot hold still).

Rules (see the sim README):

* a command naming an unknown joint, or holding a non-finite value, is rejected whole
  (:class:`CommandError`), counted by the caller and ignored;
* positions outside the joint range are clamped to it, velocities to the profile's velocity limit;
  every clamped value is counted;
* a command may name a subset of the joints; the others keep their previous targets;
* when the last joint command is older than ``timeout_s`` (wall clock), every joint that was
  commanded by joint commands holds the position it has at that moment, with zero velocity, until
  a new command arrives; hand joints keep their last target (a gripper holding an object keeps
  squeezing it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .model import SimModel


class CommandError(ValueError):
    """A command that must be ignored (the message says why)."""


@dataclass(frozen=True)
class JointTargets:
    """A validated (partial) joint command: indices into ``SimModel.joints`` and clamped values."""

    index: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    clamped: int


def validate_command(sim: SimModel, names: Sequence[str], position: Sequence[float],
                     velocity: Sequence[float] | None = None) -> JointTargets:
    """Check and clamp one joint command (raises :class:`CommandError`)."""
    if len(names) != len(position) or (velocity is not None and len(velocity) != len(names)):
        raise CommandError("names, position and velocity lengths differ")
    if len(set(names)) != len(names):
        raise CommandError("joint names repeat")
    unknown = [n for n in names if n not in sim.joints]
    if unknown:
        raise CommandError(f"unknown joints: {', '.join(unknown[:5])}")
    idx = np.array([sim.joints.index(n) for n in names], dtype=int)
    q = np.asarray(position, dtype=float)
    qd = np.zeros(len(idx)) if velocity is None else np.asarray(velocity, dtype=float)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        raise CommandError("non-finite position or velocity")
    qc = np.clip(q, sim.lower[idx], sim.upper[idx])
    vmax = sim.velocity_limit[idx]
    qdc = np.clip(qd, -vmax, vmax)
    clamped = int(np.count_nonzero(qc != q) + np.count_nonzero(qdc != qd))
    return JointTargets(idx, qc, qdc, clamped)


def hand_targets(sim: SimModel, side: str, closure: float) -> JointTargets:
    """Targets of the hand joints of ``side`` (``left``, ``right`` or ``both``) at ``closure``."""
    sides = list(sim.hands) if side == "both" else [side]
    unknown = [s for s in sides if s not in sim.hands]
    if unknown or not sides:
        raise CommandError(f"robot has no {side!r} hand (hands: {', '.join(sim.hands) or 'none'})")
    idx = np.concatenate([np.asarray(sim.hands[s].index, dtype=int) for s in sides])
    q = np.concatenate([sim.hands[s].at(closure) for s in sides])
    qc = np.clip(q, sim.lower[idx], sim.upper[idx])
    return JointTargets(idx, qc, np.zeros(len(idx)), int(np.count_nonzero(qc != q)))


def closure_of(action: str, closure: float | None) -> float:
    """HandCommand -> closure in [0, 1]: the explicit closure if given, else open 0 / close 1."""
    if closure is not None:
        return float(min(1.0, max(0.0, closure)))
    if action not in ("open", "close"):
        raise CommandError(f"unknown hand action {action!r}")
    return 1.0 if action == "close" else 0.0


class CommandState:
    """The current targets of every unit, with the hold-on-timeout watchdog.

    Mutable, single-threaded: owned by the simulation loop. Times are wall-clock seconds.
    """

    def __init__(self, sim: SimModel, timeout_s: float) -> None:
        if not timeout_s > 0:
            raise ValueError(f"command timeout must be positive, got {timeout_s}")
        self.timeout_s = timeout_s
        n = len(sim.joints)
        self.position = sim.reference.copy()
        self.velocity = np.zeros(n)
        self.hand_mask = np.zeros(n, dtype=bool)
        for hand in sim.hands.values():
            self.hand_mask[list(hand.index)] = True
        self.commanded = np.zeros(n, dtype=bool)
        """Joints that have received a joint command (the watchdog holds these)."""
        self.last_command_s: float | None = None
        self.holding = False
        self.timeouts = 0

    def apply(self, targets: JointTargets, now_s: float | None = None, *, joint_command: bool = True) -> None:
        """Take new targets; a joint command also feeds the watchdog and ends a hold."""
        self.position[targets.index] = targets.position
        self.velocity[targets.index] = targets.velocity
        if joint_command:
            self.commanded[targets.index] = True
            self.last_command_s = now_s
            self.holding = False

    def age(self, now_s: float) -> float | None:
        """Seconds since the last joint command (None if none was received)."""
        return None if self.last_command_s is None else now_s - self.last_command_s

    def check(self, now_s: float, q_measured: np.ndarray) -> bool:
        """Run the watchdog; on a new timeout latch a hold at ``q_measured``. Returns ``holding``."""
        age = self.age(now_s)
        if age is not None and age > self.timeout_s and not self.holding:
            hold = self.commanded & ~self.hand_mask
            self.position[hold] = q_measured[hold]
            self.velocity[hold] = 0.0
            self.holding = True
            self.timeouts += 1
        return self.holding
