"""Kagami speech service: typed or recognised speech -> grammar commands (paper Section V).

Subscribes ``speech/utterance`` (Utterance). For every utterance publishes a SpeechCommand on
``speech/command`` (the parse and what it will do, or the rejection with a reason and the closest
valid phrasings). Routes hand open/close to ``hands/command`` (HandCommand, straight to the
servo's hand interface) and stop / resume / emergency stop / reset to ``servo/command``
(ServoCommand). Nudges go on ``speech/command`` only; sync accumulates them.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass

from kagami.protocol import HandCommand, RejectionSpec, ServoCommand, SpeechCommand, Utterance
from kagami.runtime import Node, opt, run_service

from .context import Context
from .grammar import DEFAULT_GRAMMAR, load_grammar
from .parser import Parse, parse
from .recent import RecentIds
from .routing import route


@dataclass(frozen=True)
class SpeechConfig:
    grammar: str = opt("", "grammar file (TOML); default: the grammar.toml shipped with the service")
    max_nudge_m: float | None = opt(None, "longest single nudge in metres (default: the grammar's max_step_m)")
    max_age_s: float = opt(5.0, "reject utterances older than this by their wall-clock stamp (0: never)")


class SpeechService:
    """The service's state: grammar, context and counters (the parse itself is pure)."""

    def __init__(self, node: Node, cfg: SpeechConfig) -> None:
        self.grammar = load_grammar(cfg.grammar or DEFAULT_GRAMMAR)
        if cfg.max_nudge_m is not None and not cfg.max_nudge_m > 0:
            raise ValueError(f"--max-nudge-m must be positive, got {cfg.max_nudge_m}")
        self.cfg = cfg
        self.node = node
        self.context = Context()
        self.recent = RecentIds()
        self.lock = threading.Lock()
        self.commands = node.publisher("speech/command", SpeechCommand)
        self.hands = node.publisher("hands/command", HandCommand)
        self.servo = node.publisher("servo/command", ServoCommand)
        node.subscribe("speech/utterance", Utterance, self.on_utterance)
        node.log.info(f"grammar {self.grammar.source}: {len(self.grammar.rules)} rules, "
                      f"max nudge {self.max_step * 100:.1f} cm")

    @property
    def max_step(self) -> float:
        return self.grammar.max_step_m if self.cfg.max_nudge_m is None else self.cfg.max_nudge_m

    def _stale(self, u: Utterance) -> Parse | None:
        age = (time.time_ns() - u.header.wall_ns) / 1e9
        if self.cfg.max_age_s > 0 and age > self.cfg.max_age_s:
            reason = f"stale: said {age:.1f} s ago (limit {self.cfg.max_age_s:g} s); say it again"
            return Parse(RejectionSpec(reason=reason), f"rejected {u.text[:200]!r}: {reason}", self.context)
        return None

    def on_utterance(self, u: Utterance) -> None:
        m = self.node.metrics
        with self.lock:
            if self.recent.seen_before(u.header.source, u.header.seq):
                m.count("duplicate_utterances")
                return
            result = self._stale(u)
            if result is None:
                result = parse(u.text, self.grammar, self.context, self.max_step)
                self.context = result.context
            else:
                m.count("stale_utterances")
            origin = u.header.trace()
            r = route(result.spec)
            if r.servo is not None:
                self.servo.put(ServoCommand(header=self.servo.header(origin), action=r.servo,
                                            reason=f"speech: {u.text}"[:200]))
                m.count("servo_commands")
            if r.hand is not None:
                self.hands.put(HandCommand(header=self.hands.header(origin), side=r.hand.side, action=r.hand.action))
                m.count("hand_commands")
            self.commands.put(SpeechCommand(header=self.commands.header(origin), text=u.text, command=result.spec,
                                            describe=result.describe))
        m.count("accepted" if result.accepted else "rejected")
        self.node.log.info(result.describe, extra={"text": u.text[:200]})


def setup(node: Node, cfg: SpeechConfig) -> SpeechService:
    return SpeechService(node, cfg)


def main(argv: list[str] | None = None) -> int:
    return run_service("speech", SpeechConfig, setup, argv, description=__doc__)


if __name__ == "__main__":
    sys.exit(main())
