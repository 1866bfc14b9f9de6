"""Kagami speech service: typed or recognised speech -> grammar commands (paper Section V).

Subscribes ``speech/utterance`` (Utterance) and ``speech/audio`` (AudioChunk: spoken commands,
recognized by the grammar's own recognizer, :mod:`kagami.speech.listener`). For every utterance,
typed or spoken, publishes a SpeechCommand on
``speech/command`` (the parse and what it will do, or the rejection with a reason and the closest
valid phrasings). Routes hand open/close to ``hands/command`` (HandCommand, straight to the
servo's hand interface) and stop / resume / emergency stop / reset to ``servo/command``
(ServoCommand). Nudges go on ``speech/command`` only; sync accumulates them.
"""

from __future__ import annotations

import dataclasses
import queue
import sys
import threading
import time
from dataclasses import dataclass

from kagami.protocol import AudioChunk, HandCommand, RejectionSpec, ServoCommand, SpeechCommand, Trace, Utterance
from kagami.runtime import Node, nest, opt, run_service

from .context import Context
from .endpoint import EndpointConfig
from .grammar import DEFAULT_GRAMMAR, load_grammar
from .listener import Heard, Listener
from .parser import Parse, parse
from .recent import RecentIds
from .recognizer import Recognizer, RecognizerConfig, Vad
from .routing import route
from .spoken import parse_heard


@dataclass(frozen=True)
class SpeechConfig:
    grammar: str = opt("", "grammar file (TOML); default: the grammar.toml shipped with the service")
    max_nudge_m: float | None = opt(None, "longest single nudge in metres (default: the grammar's max_step_m)")
    max_age_s: float = opt(5.0, "reject utterances older than this by their wall-clock stamp (0: never)")
    audio: bool = opt(True, "recognize spoken commands on speech/audio")
    min_confidence: float = opt(0.5, "spoken commands below this recognizer confidence are rejected (0..1)")
    audio_queue_chunks: int = opt(250, "audio chunks waiting for the recognizer at most; beyond, chunks are "
                                       "dropped (audio_dropped) and the utterance is cut")
    endpoint: EndpointConfig = nest(EndpointConfig)
    recognizer: RecognizerConfig = nest(RecognizerConfig)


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
        self.listener: Listener | None = None
        if cfg.audio:
            if not 0 <= cfg.min_confidence <= 1:
                raise ValueError(f"--min-confidence must be in 0..1, got {cfg.min_confidence}")
            recognizer = Recognizer(self.grammar, cfg.recognizer)
            for what in recognizer.jsgf.unspeakable:
                node.log.warning(f"not speakable (typed only): {what}")
            self.listener = Listener(recognizer, Vad(cfg.endpoint.vad_mode), cfg.endpoint)
            self.audio: queue.Queue[AudioChunk | None] = queue.Queue(maxsize=max(1, cfg.audio_queue_chunks))
            node.add_counters(self._audio_counters)
            self._worker = threading.Thread(target=self._hear_loop, name="speech-audio", daemon=True)
            self._worker.start()
            node.subscribe("speech/audio", AudioChunk, self.on_audio)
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
            self._publish(result, u.text, u.header.trace())

    def _publish(self, result: Parse, text: str, origin: Trace, *, spoken: bool = False,
                 confidence: float = 1.0) -> None:
        """Route and publish one parse (called with the lock held)."""
        m = self.node.metrics
        r = route(result.spec)
        if r.servo is not None:
            self.servo.put(ServoCommand(header=self.servo.header(origin), action=r.servo,
                                        reason=f"speech: {text}"[:200]))
            m.count("servo_commands")
        if r.hand is not None:
            self.hands.put(HandCommand(header=self.hands.header(origin), side=r.hand.side, action=r.hand.action))
            m.count("hand_commands")
        self.commands.put(SpeechCommand(header=self.commands.header(origin), text=text[:500], command=result.spec,
                                        describe=result.describe, spoken=spoken,
                                        confidence=min(1.0, max(0.0, confidence))))
        m.count("accepted" if result.accepted else "rejected")
        if spoken:
            m.count("spoken_accepted" if result.accepted else "spoken_rejected")
        self.node.log.info(result.describe, extra={"text": text[:200], "spoken": spoken})

    # ------------------------------------------------------------ spoken commands
    def on_audio(self, chunk: AudioChunk) -> None:
        """Zenoh thread: queue the chunk for the recognizer thread (never blocks; drops when full)."""
        try:
            self.audio.put_nowait(chunk)
        except queue.Full:
            self.node.metrics.count("audio_dropped")

    def _hear_loop(self) -> None:
        assert self.listener is not None
        while True:
            chunk = self.audio.get()
            if chunk is None:
                return
            try:
                heard = self.listener.push(chunk.stream, chunk.start_sample, chunk.samples, chunk.end)
            except Exception as exc:  # noqa: BLE001 - a recognizer failure must not kill the service
                self.node.count_error("recognizer_errors", "speech/audio", exc, exc_info=True)
                continue
            for h in heard:
                self._on_heard(h, chunk.header.trace())

    def _on_heard(self, heard: Heard, origin: Trace) -> None:
        r = heard.recognition
        with self.lock:
            result = parse_heard(heard, self.grammar, self.context, self.max_step, self.cfg.min_confidence)
            self.context = result.context
            self._publish(result, r.text if r else "", origin, spoken=True, confidence=r.confidence if r else 0.0)
        if r is not None:
            self.node.metrics.count("recognition_ms", round(r.cpu_s * 1000))
            self.node.metrics.count("recognized_audio_ms", round(r.audio_s * 1000))

    def _audio_counters(self) -> dict[str, int]:
        assert self.listener is not None
        c = dataclasses.asdict(self.listener.counters)
        return {f"audio_{k}" if not k.startswith("audio") else k: v for k, v in c.items()}

    def close(self) -> None:
        if self.listener is not None:
            try:
                self.audio.put_nowait(None)
            except queue.Full:
                pass


def setup(node: Node, cfg: SpeechConfig) -> SpeechService:
    return SpeechService(node, cfg)


def main(argv: list[str] | None = None) -> int:
    return run_service("speech", SpeechConfig, setup, argv, description=__doc__)


if __name__ == "__main__":
    sys.exit(main())
