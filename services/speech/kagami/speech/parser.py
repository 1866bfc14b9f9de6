"""Utterance -> command, by the grammar file (paper Section V).

``parse(text, grammar, context)`` tokenizes, drops filler words, matches every rule pattern and
builds the command of each complete reading. Exactly one meaning is accepted; two different
meanings are rejected as ambiguous; no reading is rejected with a reason and the closest valid
phrasings. Only when nothing matches do the grammar's safety keywords apply ("... stop ..."
stops, "emergency ..." e-stops): stopping is never an unsafe guess, moving would be.

A nudge is the paper's task displacement Δp_i of one descriptor (p_d = p_r + Δp): a unit
direction of the robot base frame (x forward, y left, z up) times a length, clamped to the
maximum step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from kagami.protocol import (EStopSpec, HandCommandSpec, NudgeSpec, RejectionSpec, ResetSpec, ResumeSpec,
                             StopSpec)
from kagami.protocol.messages import CommandSpec

from .context import Context
from .grammar import Grammar
from .matcher import Slots, match
from .suggest import closest_phrasings, rejection_reason
from .tokens import contains_phrase, drop_phrases, tokenize


@dataclass(frozen=True)
class Parse:
    """The outcome of one utterance: the command, what it will do, and the next context."""

    spec: CommandSpec
    describe: str
    context: Context

    @property
    def accepted(self) -> bool:
        return not isinstance(self.spec, RejectionSpec)


@dataclass(frozen=True)
class _Built:
    spec: CommandSpec | None
    describe: str = ""
    reason: str = ""


_FIXED: dict[str, tuple[type, str]] = {
    "stop": (StopSpec, "stop: hold the current posture and clear all nudges"),
    "resume": (ResumeSpec, "resume tracking from the current posture"),
    "estop": (EStopSpec, "EMERGENCY STOP (latched until reset)"),
    "reset": (ResetSpec, "reset: clear all nudges and release a latched emergency stop"),
}


def _length(slots: Slots, g: Grammar) -> float | None:
    """The amount of a nudge in metres (None: none was said)."""
    if "number" in slots:
        return float(slots["number"]) * float(slots["unit"])
    if "magnitude" in slots:
        return float(slots["magnitude"])
    return None


def _vector(direction: tuple[float, ...], length: float) -> list[float]:
    return [round(d * length, 9) + 0.0 for d in direction]


def _nudge(descriptor: str, direction: tuple[float, ...], length: float, g: Grammar, max_step: float,
           prefix: str = "") -> _Built:
    if not length > 0:
        return _Built(None, reason="a nudge needs a distance greater than zero")
    note = ""
    if length > max_step:
        note = f"; clamped from {length * 100:.1f} cm to the {max_step * 100:.1f} cm limit"
        length = max_step
    spec = NudgeSpec(descriptor=descriptor, displacement=_vector(direction, length))
    name = g.entry_of("direction", direction) or g.entry_of("dirverb", direction) or "along"
    side = next((s for s, d in g.descriptors.items() if d == descriptor), "")
    hand = f"the {side} hand ({descriptor})" if side else descriptor
    dp = ", ".join(f"{v:+.4f}" for v in spec.displacement)
    return _Built(spec, f"{prefix}move {hand} {name} {length * 100:.1f} cm: Δp = [{dp}] m in the robot base frame "
                        f"(x forward, y left, z up){note}")


def _build(command: str, slots: Slots, g: Grammar, ctx: Context, max_step: float) -> _Built:
    if command in _FIXED:
        cls, text = _FIXED[command]
        return _Built(cls(), text)
    if command == "hand":
        side, action = slots["side"], slots["hand_action"]
        what = "both hands" if side == "both" else f"the {side} hand"
        return _Built(HandCommandSpec(side=side, action=action), f"{action} {what}")
    if command == "nudge":
        if "side" in slots:
            if slots["side"] == "both":
                return _Built(None, reason="a nudge moves one hand at a time: say left or right")
            descriptor = g.descriptors[slots["side"]]
        elif ctx.last_descriptor is not None:
            descriptor = ctx.last_descriptor
        else:
            return _Built(None, reason="'it' refers to no hand yet: say which hand (left or right)")
        length = _length(slots, g)
        return _nudge(descriptor, tuple(slots["direction"]), g.default_step_m if length is None else length, g, max_step)
    if command == "repeat":
        last = ctx.last_nudge
        if last is None:
            return _Built(None, reason="nothing to repeat: no nudge since the start, the last stop or reset")
        norm = math.sqrt(sum(v * v for v in last.displacement))
        direction = tuple(v / norm for v in last.displacement)
        length = _length(slots, g)
        return _nudge(last.descriptor, direction, norm if length is None else length, g, max_step, prefix="again: ")
    raise ValueError(f"unknown command {command!r}")  # pragma: no cover - checked when loading


def _reject(text: str, tokens: tuple[str, ...], g: Grammar, ctx: Context, reason: str) -> Parse:
    spec = RejectionSpec(reason=reason[:500], suggestions=closest_phrasings(tokens, g))
    return Parse(spec, f"rejected {text[:200]!r}: {reason}"[:500], ctx)


def _safety(tokens: tuple[str, ...], g: Grammar) -> tuple[CommandSpec, str] | None:
    if any(contains_phrase(tokens, p) for p in g.safety_estop):
        return EStopSpec(), "EMERGENCY STOP (safety keyword heard; latched until reset)"
    if any(contains_phrase(tokens, p) for p in g.safety_stop):
        return StopSpec(), "stop (safety keyword heard in an utterance outside the grammar): hold and clear nudges"
    return None


def readings(tokens: tuple[str, ...], g: Grammar) -> list[tuple[str, Slots]]:
    """Every (command, slots) reading of filler-free ``tokens`` over all rules."""
    return [(rule.command, slots) for rule in g.rules for pattern in rule.patterns
            for slots in match(pattern, tokens, g)]


def parse(text: str, g: Grammar, ctx: Context = Context(), max_step_m: float | None = None) -> Parse:
    """Parse one utterance in context. ``max_step_m`` overrides the grammar's nudge limit."""
    max_step = g.max_step_m if max_step_m is None else max_step_m
    tokens = drop_phrases(tokenize(text), g.fillers)
    if not tokens:
        return _reject(text, tokens, g, ctx, "empty utterance" if not tokenize(text) else "only filler words")
    built: list[_Built] = [_build(c, s, g, ctx, max_step) for c, s in readings(tokens, g)]
    accepted: list[_Built] = []
    for b in built:
        if b.spec is not None and all(b.spec != a.spec for a in accepted):
            accepted.append(b)
    if len(accepted) == 1:
        spec: Any = accepted[0].spec
        return Parse(spec, accepted[0].describe[:500], ctx.after(spec))
    safety = _safety(tokens, g)
    if safety is not None:
        return Parse(safety[0], safety[1], ctx.after(safety[0]))
    if len(accepted) > 1:
        meanings = " | ".join(a.describe for a in accepted[:3])
        return _reject(text, tokens, g, ctx, f"ambiguous, it could mean: {meanings}")
    refused = [b.reason for b in built if b.reason]
    return _reject(text, tokens, g, ctx, refused[0] if refused else rejection_reason(tokens, g))
